/* Reset handling of the stm32f4 port: RCC_CSR flags on silicon, a RAM record under QEMU. */
#include "ports/stm32f4/reset.h"

#include <stdbool.h>

#include "ports/stm32f4/board.h"
#include "ports/stm32f4/actuators.h"
#include "ports/stm32f4/motor.h"
#include "ports/stm32f4/safety_io.h"
#include "ports/stm32f4/watchdog_logic.h"

static hal_reset_cause_t captured = HAL_RESET_UNKNOWN;

/* The cause of a reset the firmware itself requested, left in RAM (which survives a system reset)
 * for the next boot. QEMU's RCC_CSR reads 0, so there every cause comes from here (QEMU starts
 * with zeroed RAM: no record means power-on). Silicon reports its own flags, except for a fault:
 * RCC_CSR would call that a software reset, so the record says FAULT. */
#define RESET_RECORD_MAGIC 0x7DC2E5E7u
static struct {
    uint32_t magic;
    uint32_t cause;
    uint8_t driven_before, driven_after;   /* a fault's: outputs driven at it, and after the cut */
} reset_record __attribute__((section(".noinit")));

static uint8_t fault_driven_before, fault_driven_after;

void reset_capture_cause(void)
{
    bool recorded = reset_record.magic == RESET_RECORD_MAGIC;
    hal_reset_cause_t cause = (hal_reset_cause_t)reset_record.cause;
    fault_driven_before = reset_record.driven_before;
    fault_driven_after = reset_record.driven_after;
    reset_record.magic = 0;
#if BOARD_WATCHDOG_EMULATED
    captured = recorded ? cause : HAL_RESET_POWER_ON;
#else
    captured = recorded && cause == HAL_RESET_FAULT ? HAL_RESET_FAULT
                                                    : reset_cause_from_rcc_csr(RCC->CSR);
    RCC->CSR |= RCC_CSR_RMVF;  /* clear, so the next boot sees only its own reset's flags */
#endif
}

hal_reset_cause_t reset_cause(void)
{
    return captured;
}

bool reset_fault_outputs(uint8_t *driven_before, uint8_t *driven_after)
{
    *driven_before = fault_driven_before;
    *driven_after = fault_driven_after;
    return captured == HAL_RESET_FAULT;
}

void reset_now(hal_reset_cause_t cause)
{
    __asm volatile("cpsid i" ::: "memory");
    uint8_t before = actuators_driven();
    safety_io_drivers_off();
    actuators_cut();
    reset_record.driven_before = before;
    reset_record.driven_after = actuators_driven();
    reset_record.cause = (uint32_t)cause;
    reset_record.magic = RESET_RECORD_MAGIC;
    dsb();
    SCB->AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    dsb();
    for (;;) {
    }
}
