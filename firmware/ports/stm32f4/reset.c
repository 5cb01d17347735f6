/* Reset handling of the stm32f4 port: RCC_CSR flags on silicon, a RAM record under QEMU. */
#include "ports/stm32f4/reset.h"

#include "ports/stm32f4/board.h"
#include "ports/stm32f4/motor.h"
#include "ports/stm32f4/safety_io.h"
#include "ports/stm32f4/watchdog_logic.h"

static hal_reset_cause_t captured = HAL_RESET_UNKNOWN;

#if BOARD_WATCHDOG_EMULATED
/* QEMU's RCC_CSR reads 0, but RAM survives a system reset there: the cause of a reset the
 * firmware itself requested is left here for the next boot. QEMU starts with zeroed RAM, so a
 * missing record means power-on. */
#define RESET_RECORD_MAGIC 0x7DC2E5E7u
static struct {
    uint32_t magic;
    uint32_t cause;
} reset_record __attribute__((section(".noinit")));
#endif

void reset_capture_cause(void)
{
#if BOARD_WATCHDOG_EMULATED
    captured = reset_record.magic == RESET_RECORD_MAGIC ? (hal_reset_cause_t)reset_record.cause
                                                        : HAL_RESET_POWER_ON;
    reset_record.magic = 0;
#else
    captured = reset_cause_from_rcc_csr(RCC->CSR);
    RCC->CSR |= RCC_CSR_RMVF;  /* clear, so the next boot sees only its own reset's flags */
#endif
}

hal_reset_cause_t reset_cause(void)
{
    return captured;
}

void reset_now(hal_reset_cause_t cause)
{
    __asm volatile("cpsid i" ::: "memory");
    safety_io_drivers_off();
    motor_all_off();
#if BOARD_WATCHDOG_EMULATED
    reset_record.cause = (uint32_t)cause;
    reset_record.magic = RESET_RECORD_MAGIC;
#else
    (void)cause;  /* silicon records SFTRSTF / IWDGRSTF itself */
#endif
    dsb();
    SCB->AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    dsb();
    for (;;) {
    }
}
