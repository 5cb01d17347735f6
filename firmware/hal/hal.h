/* The board seam: every function a port (native fake, sim, stm32f4) provides to the core. */
#ifndef TDCR_HAL_H
#define TDCR_HAL_H

/*
 * Rules for implementers:
 * - Called from the main loop, except what the control tick calls from the port's timer
 *   interrupt (hal_tick_start): hal_micros, hal_encoder_count, hal_estop_input, hal_pwm_set,
 *   hal_driver_enable, hal_watchdog_kick. Those must be safe to call from that interrupt; the
 *   rest (serial, flash, counters) only ever runs in the main loop.
 * - No call blocks: serial I/O moves what fits and returns; flash calls may take the time the
 *   part needs for one page (the core only touches flash when disarmed).
 * - Channels are numbered 0..HAL_MAX_CHANNELS-1; a port with fewer channels ignores writes to
 *   the missing ones and reads 0 from them.
 */

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define HAL_MAX_CHANNELS 6      /* actuator channels a board may offer (two segments)      */
#define HAL_PWM_MAX 32767       /* |duty| full scale: +HAL_PWM_MAX extends, -HAL_PWM_MAX retracts */
#define HAL_UNIQUE_ID_BYTES 12  /* 96-bit device id, as on STM32 parts                    */

/* Bring up clocks, timers, PWM (all outputs at 0), serial, flash access; called once first. */
void hal_init(void);

/* Start the control tick: call app_timer_interrupt() (core/app.h) every period_us from a timer
 * interrupt that preempts the communication interrupts. Returns false when the port has no such
 * timer for this period: the main loop then runs the tick itself (sim, native, or a period the
 * port's timer cannot make). */
bool hal_tick_start(uint32_t period_us);

/* Mask the tick's interrupt (and any below it) until hal_unlock; nestable: the token restores
 * what was before. Held only for short, bounded sections (docs/firmware.md). */
uint32_t hal_lock(void);
void hal_unlock(uint32_t token);

/* Monotonic microseconds since boot; wraps at 2^32 (71.6 min), the core extends it to 64 bit. */
uint32_t hal_micros(void);

/* Set the signed duty of one H-bridge channel, -HAL_PWM_MAX..HAL_PWM_MAX; 0 is coast/off. */
void hal_pwm_set(uint8_t channel, int16_t duty);

/* Raw 16-bit quadrature counter of one channel; free-running, wraps, never reset by the port. */
uint16_t hal_encoder_count(uint8_t channel);

/* Copy up to max received bytes into buf without waiting; returns how many were copied. */
size_t hal_serial_read(uint8_t *buf, size_t max);

/* Queue up to len bytes for sending without waiting; returns how many were accepted. */
size_t hal_serial_write(const uint8_t *buf, size_t len);

/* Whether the host link is the board's own serial port (a USB/UART cable to this board), not a
 * network or a shared bus: a factory wipe over it also clears the signing key (core/signing.h). */
bool hal_link_is_local(void);

/* Number of flash pages reserved for storage: 0-1 the parameters (the core needs at least 2),
 * 2 the signing key (core/key_store.h; without it the board cannot be keyed). */
uint32_t hal_flash_page_count(void);

/* Size in bytes of each reserved page (all pages are the same size). */
uint32_t hal_flash_page_size(void);

/* Read len bytes at offset inside page into dst; false if the range is outside the page. */
bool hal_flash_read(uint32_t page, uint32_t offset, void *dst, uint32_t len);

/* Erase one page (contents become the part's erased value); false on failure. */
bool hal_flash_erase(uint32_t page);

/* Program len bytes at offset (4-byte aligned offset and len) into an erased page; false on failure. */
bool hal_flash_program(uint32_t page, uint32_t offset, const void *src, uint32_t len);

/* The hardware e-stop input, sampled once per control tick: true while it is asserted. A board
 * without one wired returns false by its configuration (never by reading a floating pin); its
 * documentation says which. */
bool hal_estop_input(void);

/* The actuator drivers' enable line: the core turns it on only while ARMED or HOMING (after
 * the duties are written), off before anything else; a board without one ignores it. */
void hal_driver_enable(bool on);

/* What the link lost below the core's parser, counted since boot. */
typedef struct {
    uint32_t rx_overruns;    /* received bytes lost: serial overrun/framing, receive buffer full */
    uint32_t can_errors;     /* CAN frames lost: reassembly drops, FIFO overruns, bus-off events */
} hal_link_counters_t;

void hal_link_counters(hal_link_counters_t *out);

/* Feed the independent hardware watchdog; the core calls it once per control tick. */
void hal_watchdog_kick(void);

/* Reset the board; does not return on hardware. A test fake may return: the core then re-inits. */
void hal_reboot(void);

/* Why the board last started (values as the dialect's TDCR_RESET_CAUSE). */
typedef enum {
    HAL_RESET_UNKNOWN = 0,
    HAL_RESET_POWER_ON = 1,
    HAL_RESET_SOFTWARE = 2,
    HAL_RESET_HW_WATCHDOG = 3,
    HAL_RESET_PIN = 4,
    HAL_RESET_FAULT = 5,     /* a CPU fault (e.g. the stack hit its guard); outputs cut first */
} hal_reset_cause_t;

/* TEST ONLY (TDCR_ENABLE_TEST_COMMANDS): overflow the stack on purpose, to prove the guard cuts
 * the outputs and resets with HAL_RESET_FAULT. Returns false at once where the port has no
 * guard to prove (it does not return where it has one). */
bool hal_test_stack_overflow(void);

/* Cause of the last reset, read once at boot (e.g. from RCC_CSR on STM32). */
hal_reset_cause_t hal_reset_cause(void);

/* Copy the device's 96-bit unique id into out. */
void hal_unique_id(uint8_t out[HAL_UNIQUE_ID_BYTES]);

#endif /* TDCR_HAL_H */
