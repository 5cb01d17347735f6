/* Hardware-free watchdog arithmetic of the stm32f4 port (IWDG timing, reset-cause decoding), host-testable. */
#ifndef TDCR_STM32F4_WATCHDOG_LOGIC_H
#define TDCR_STM32F4_WATCHDOG_LOGIC_H

#include <stdbool.h>
#include <stdint.h>

#include "hal/hal.h"

/* The IWDG runs from the LSI RC oscillator, which the F405 and F446 datasheets only bound to
 * 17-47 kHz (32 kHz typical). A timeout is therefore a range; we size it from the fast end so
 * a healthy loop is never reset, and report the slow end as the worst-case detection time. */
#define IWDG_LSI_MIN_HZ 17000u
#define IWDG_LSI_TYPICAL_HZ 32000u
#define IWDG_LSI_MAX_HZ 47000u
#define IWDG_RELOAD_MAX 0x0FFFu          /* 12-bit reload register                        */
#define IWDG_PRESCALER_CODE_MAX 6u       /* PR = 0..6 divides the LSI by 4 << PR (4..256)  */

typedef struct {
    uint8_t prescaler_code;   /* value for IWDG_PR                                     */
    uint16_t reload;          /* value for IWDG_RLR                                    */
    uint32_t shortest_us;     /* timeout with the fastest LSI (47 kHz)                 */
    uint32_t typical_us;      /* timeout with the typical LSI (32 kHz)                 */
    uint32_t longest_us;      /* timeout with the slowest LSI (17 kHz)                 */
} iwdg_plan_t;

/* Choose the finest prescaler whose timeout is at least min_timeout_us even with the fastest
 * LSI. False if no setting reaches it (above ~22 s). */
bool iwdg_plan(uint32_t min_timeout_us, iwdg_plan_t *out);

/* RCC_CSR reset flags (RM0090/RM0390 section 6.3/7.3, RCC_CSR). */
#define RCC_CSR_BORRSTF (1u << 25)
#define RCC_CSR_PINRSTF (1u << 26)
#define RCC_CSR_PORRSTF (1u << 27)
#define RCC_CSR_SFTRSTF (1u << 28)
#define RCC_CSR_IWDGRSTF (1u << 29)
#define RCC_CSR_WWDGRSTF (1u << 30)
#define RCC_CSR_LPWRRSTF (1u << 31)

/* Why the part last reset, from RCC_CSR as read before its flags are cleared. Every internal
 * reset also pulses NRST and so sets PINRSTF; a power-on sets POR, BOR and PIN together. */
hal_reset_cause_t reset_cause_from_rcc_csr(uint32_t csr);

#endif /* TDCR_STM32F4_WATCHDOG_LOGIC_H */
