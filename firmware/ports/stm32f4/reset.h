/* Reset handling of the stm32f4 port: why the part started, and resetting it on purpose. */
#ifndef TDCR_STM32F4_RESET_H
#define TDCR_STM32F4_RESET_H

#include <stdbool.h>
#include <stdint.h>

#include "hal/hal.h"

/* Read (and clear) the reset flags; call once, first thing at boot. */
void reset_capture_cause(void);

/* What reset_capture_cause found. */
hal_reset_cause_t reset_cause(void);

/* After a HAL_RESET_FAULT: how many outputs were driven when the fault struck and how many still
 * were after the handler cut them (0). False after any other reset. */
bool reset_fault_outputs(uint8_t *driven_before, uint8_t *driven_after);

/* Stop the actuators and reset the part now. The cause is what the next boot should report
 * where the hardware cannot tell (QEMU's RCC keeps no flags); silicon reports its own flags. */
__attribute__((noreturn)) void reset_now(hal_reset_cause_t cause);

#endif /* TDCR_STM32F4_RESET_H */
