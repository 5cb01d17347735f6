/* Native fake board: the hal implemented in RAM, with knobs tests and the bench turn. */
#ifndef TDCR_PORTS_NATIVE_HAL_NATIVE_H
#define TDCR_PORTS_NATIVE_HAL_NATIVE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal/hal.h"

#define FAKE_FLASH_PAGES_MAX 4
#define FAKE_FLASH_PAGE_SIZE_MAX 4096
#define FAKE_SERIAL_BUFFER 8192

/* Everything back to power-on: time 0, outputs 0, empty serial, 3 erased 2 KiB flash pages
 * (2 for the parameters, 1 for the signing key), the link not local. */
void fake_reset(void);

/* Virtual clock (hal_micros returns its low 32 bits). */
void fake_time_set_us(uint64_t us);
void fake_time_advance_us(uint64_t us);
uint64_t fake_time_us(void);

/* Duty last written to a channel, and how many hal_pwm_set calls there were. */
int16_t fake_pwm(uint8_t channel);
uint32_t fake_pwm_writes(void);

/* Raw counter value hal_encoder_count returns for a channel. */
void fake_encoder_set(uint8_t channel, uint16_t raw);

/* Serial: bytes the firmware will read, bytes it wrote, and a cap on what hal_serial_write
 * accepts per call (SIZE_MAX = unlimited) to exercise the non-blocking path. */
void fake_serial_inject(const uint8_t *data, size_t len);
size_t fake_serial_take(uint8_t *out, size_t max);   /* removes them */
size_t fake_serial_pending_rx(void);
void fake_serial_set_write_limit(size_t per_call);

/* Flash geometry and failure injection. program_budget: bytes that may still be programmed
 * before "power is lost" (later programs and erases are silently dropped, as if the MCU had
 * died); SIZE_MAX = no cut. */
void fake_flash_configure(uint32_t pages, uint32_t page_size, uint8_t erased_value);
void fake_flash_set_program_budget(size_t bytes);
void fake_flash_fail_erase(bool fail);
void fake_flash_fail_program(bool fail);
uint8_t *fake_flash_page(uint32_t page);              /* direct access, e.g. to flip bits */

/* Watchdog kicks and reboot requests seen. */
uint32_t fake_watchdog_kicks(void);
uint32_t fake_reboots(void);

/* The hardware e-stop input, the driver-enable line the core last set, the link's losses. */
void fake_set_estop_input(bool asserted);
bool fake_driver_enabled(void);
void fake_set_link_counters(uint32_t rx_overruns, uint32_t can_errors);
/* What hal_link_is_local answers: the link is the board's own serial port. */
void fake_set_link_local(bool local);

/* How deep hal_lock is held now (0 between main-loop calls: every section released). */
uint32_t fake_lock_depth(void);

void fake_set_unique_id(const uint8_t id[HAL_UNIQUE_ID_BYTES]);
void fake_set_reset_cause(hal_reset_cause_t cause);

#endif /* TDCR_PORTS_NATIVE_HAL_NATIVE_H */
