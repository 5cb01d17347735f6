/* Native fake board: every hal function backed by RAM so tests and the bench need no hardware. */
#include "ports/native/hal_native.h"

#include <string.h>

static struct {
    uint64_t time_us;
    int16_t pwm[HAL_MAX_CHANNELS];
    uint32_t pwm_writes;
    uint16_t encoder[HAL_MAX_CHANNELS];
    uint8_t rx[FAKE_SERIAL_BUFFER];
    size_t rx_head, rx_len;
    uint8_t tx[FAKE_SERIAL_BUFFER];
    size_t tx_len;
    size_t write_limit;
    uint8_t flash[FAKE_FLASH_PAGES_MAX][FAKE_FLASH_PAGE_SIZE_MAX];
    uint32_t flash_pages, flash_page_size;
    uint8_t erased_value;
    size_t program_budget;
    bool fail_erase, fail_program;
    uint32_t kicks, reboots;
    uint8_t uid[HAL_UNIQUE_ID_BYTES];
    hal_reset_cause_t reset_cause;
    bool estop_input;
    bool driver_enabled;
    hal_link_counters_t link_counters;
    bool link_local;
} fake;

void fake_reset(void)
{
    memset(&fake, 0, sizeof fake);
    fake.write_limit = SIZE_MAX;
    fake_flash_configure(3, 2048, 0xFF);
    fake.program_budget = SIZE_MAX;
    for (uint8_t i = 0; i < HAL_UNIQUE_ID_BYTES; i++) {
        fake.uid[i] = (uint8_t)(0xA0 + i);
    }
    fake.reset_cause = HAL_RESET_POWER_ON;
}

void fake_time_set_us(uint64_t us) { fake.time_us = us; }
void fake_time_advance_us(uint64_t us) { fake.time_us += us; }
uint64_t fake_time_us(void) { return fake.time_us; }
int16_t fake_pwm(uint8_t channel) { return channel < HAL_MAX_CHANNELS ? fake.pwm[channel] : 0; }
uint32_t fake_pwm_writes(void) { return fake.pwm_writes; }

void fake_encoder_set(uint8_t channel, uint16_t raw)
{
    if (channel < HAL_MAX_CHANNELS) {
        fake.encoder[channel] = raw;
    }
}

void fake_serial_inject(const uint8_t *data, size_t len)
{
    if (fake.rx_head > 0) {   /* compact so injected data always fits from the start */
        memmove(fake.rx, fake.rx + fake.rx_head, fake.rx_len);
        fake.rx_head = 0;
    }
    size_t room = FAKE_SERIAL_BUFFER - fake.rx_len;
    len = len < room ? len : room;
    memcpy(fake.rx + fake.rx_len, data, len);
    fake.rx_len += len;
}

size_t fake_serial_take(uint8_t *out, size_t max)
{
    size_t n = fake.tx_len < max ? fake.tx_len : max;
    memcpy(out, fake.tx, n);
    memmove(fake.tx, fake.tx + n, fake.tx_len - n);
    fake.tx_len -= n;
    return n;
}

size_t fake_serial_pending_rx(void) { return fake.rx_len; }
void fake_serial_set_write_limit(size_t per_call) { fake.write_limit = per_call; }

void fake_flash_configure(uint32_t pages, uint32_t page_size, uint8_t erased_value)
{
    fake.flash_pages = pages <= FAKE_FLASH_PAGES_MAX ? pages : FAKE_FLASH_PAGES_MAX;
    fake.flash_page_size = page_size <= FAKE_FLASH_PAGE_SIZE_MAX ? page_size
                                                                 : FAKE_FLASH_PAGE_SIZE_MAX;
    fake.erased_value = erased_value;
    memset(fake.flash, erased_value, sizeof fake.flash);
}

void fake_flash_set_program_budget(size_t bytes) { fake.program_budget = bytes; }
void fake_flash_fail_erase(bool fail) { fake.fail_erase = fail; }
void fake_flash_fail_program(bool fail) { fake.fail_program = fail; }
uint8_t *fake_flash_page(uint32_t page) { return page < fake.flash_pages ? fake.flash[page] : NULL; }
uint32_t fake_watchdog_kicks(void) { return fake.kicks; }
uint32_t fake_reboots(void) { return fake.reboots; }
void fake_set_unique_id(const uint8_t id[HAL_UNIQUE_ID_BYTES]) { memcpy(fake.uid, id, HAL_UNIQUE_ID_BYTES); }
void fake_set_reset_cause(hal_reset_cause_t cause) { fake.reset_cause = cause; }

/* ---- the hal ---- */

void hal_init(void)
{
    memset(fake.pwm, 0, sizeof fake.pwm);
}

uint32_t hal_micros(void) { return (uint32_t)fake.time_us; }

/* No interrupts here: the core's main loop runs the tick (tests call control_tick directly to
 * play an interrupt's timing). The lock only counts, so tests can see it is always released. */
bool hal_tick_start(uint32_t period_us)
{
    (void)period_us;
    return false;
}

static uint32_t lock_depth;

/* No stack guard to prove here (an overflow of a host process is the OS's business). */
bool hal_test_stack_overflow(void)
{
    return false;
}

uint32_t hal_lock(void)
{
    return lock_depth++;
}

void hal_unlock(uint32_t token)
{
    lock_depth = token;
}

uint32_t fake_lock_depth(void) { return lock_depth; }

void hal_pwm_set(uint8_t channel, int16_t duty)
{
    if (channel < HAL_MAX_CHANNELS) {
        fake.pwm[channel] = duty;
    }
    fake.pwm_writes++;
}

uint16_t hal_encoder_count(uint8_t channel)
{
    return channel < HAL_MAX_CHANNELS ? fake.encoder[channel] : 0;
}

size_t hal_serial_read(uint8_t *buf, size_t max)
{
    size_t n = fake.rx_len < max ? fake.rx_len : max;
    memcpy(buf, fake.rx + fake.rx_head, n);
    fake.rx_head += n;
    fake.rx_len -= n;
    if (fake.rx_len == 0) {
        fake.rx_head = 0;
    }
    return n;
}

size_t hal_serial_write(const uint8_t *buf, size_t len)
{
    size_t room = FAKE_SERIAL_BUFFER - fake.tx_len;
    size_t n = len < room ? len : room;
    n = n < fake.write_limit ? n : fake.write_limit;
    memcpy(fake.tx + fake.tx_len, buf, n);
    fake.tx_len += n;
    return n;
}

uint32_t hal_flash_page_count(void) { return fake.flash_pages; }
uint32_t hal_flash_page_size(void) { return fake.flash_page_size; }

static bool in_page(uint32_t page, uint32_t offset, uint32_t len)
{
    return page < fake.flash_pages && offset <= fake.flash_page_size &&
           len <= fake.flash_page_size - offset;
}

bool hal_flash_read(uint32_t page, uint32_t offset, void *dst, uint32_t len)
{
    if (!in_page(page, offset, len)) {
        return false;
    }
    memcpy(dst, &fake.flash[page][offset], len);
    return true;
}

bool hal_flash_erase(uint32_t page)
{
    if (page >= fake.flash_pages || fake.fail_erase) {
        return false;
    }
    if (fake.program_budget == 0) {
        return true;   /* power already lost: nothing happens */
    }
    memset(fake.flash[page], fake.erased_value, fake.flash_page_size);
    return true;
}

bool hal_flash_program(uint32_t page, uint32_t offset, const void *src, uint32_t len)
{
    if (!in_page(page, offset, len) || (offset % 4) != 0 || (len % 4) != 0 ||
        fake.fail_program) {
        return false;
    }
    const uint8_t *bytes = src;
    for (uint32_t i = 0; i < len && fake.program_budget > 0; i++) {
        /* Programming only moves bits away from the erased value, as on real flash. */
        uint8_t *cell = &fake.flash[page][offset + i];
        *cell = fake.erased_value == 0xFF ? (uint8_t)(*cell & bytes[i]) : (uint8_t)(*cell | bytes[i]);
        if (fake.program_budget != SIZE_MAX) {
            fake.program_budget--;
        }
    }
    return true;
}

void hal_watchdog_kick(void) { fake.kicks++; }
void hal_reboot(void) { fake.reboots++; }
void hal_unique_id(uint8_t out[HAL_UNIQUE_ID_BYTES]) { memcpy(out, fake.uid, HAL_UNIQUE_ID_BYTES); }
hal_reset_cause_t hal_reset_cause(void) { return fake.reset_cause; }

void fake_set_estop_input(bool asserted) { fake.estop_input = asserted; }
bool fake_driver_enabled(void) { return fake.driver_enabled; }
void fake_set_link_counters(uint32_t rx_overruns, uint32_t can_errors)
{
    fake.link_counters.rx_overruns = rx_overruns;
    fake.link_counters.can_errors = can_errors;
}

bool hal_estop_input(void) { return fake.estop_input; }
void hal_driver_enable(bool on) { fake.driver_enabled = on; }
void hal_link_counters(hal_link_counters_t *out) { *out = fake.link_counters; }

void fake_set_link_local(bool local) { fake.link_local = local; }
bool hal_link_is_local(void) { return fake.link_local; }
