/* Stack guard of the stm32f4 port: MPU region 0, no access, over the lowest 512 B of the stack. */
#include "ports/stm32f4/mpu.h"

#include <stdbool.h>
#include <stdint.h>

#include "hal/hal.h"
#include "ports/stm32f4/regs.h"

/* PMSAv7 registers (ARMv7-M ARM B3.5; PM0214 4.5). */
#define MPU_CTRL REG32(0xE000ED94u)
#define MPU_RNR REG32(0xE000ED98u)
#define MPU_RBAR REG32(0xE000ED9Cu)
#define MPU_RASR REG32(0xE000EDA0u)
#define MPU_CTRL_ENABLE (1u << 0)
#define MPU_CTRL_PRIVDEFENA (1u << 2)   /* the default map where no region applies */
/* HFNMIENA (bit 1) stays 0: the MPU is off in the HardFault handler and for its stacking, so
 * the fault can be taken on the guard itself and the handler can run. */
#define MPU_RASR_ENABLE (1u << 0)
#define MPU_RASR_SIZE(log2_bytes) (((log2_bytes) - 1u) << 1)
#define MPU_RASR_AP_NONE (0u << 24)
#define MPU_RASR_XN (1u << 28)

#define GUARD_LOG2_BYTES 9u   /* 512 B: STACK_GUARD_BYTES in stm32f4_sections.ld */

extern uint32_t _stack_guard;

void mpu_guard_stack(void)
{
    MPU_RNR = 0;
    MPU_RBAR = (uint32_t)(uintptr_t)&_stack_guard;   /* 512-aligned by the linker script */
    MPU_RASR = MPU_RASR_XN | MPU_RASR_AP_NONE | MPU_RASR_SIZE(GUARD_LOG2_BYTES) | MPU_RASR_ENABLE;
    MPU_CTRL = MPU_CTRL_PRIVDEFENA | MPU_CTRL_ENABLE;
    dsb();
    isb();
}

#ifdef TDCR_ENABLE_TEST_COMMANDS
/* Each level keeps 64 bytes and its return address on the stack and uses them after the call,
 * so the compiler can neither drop the frames nor turn the recursion into a loop. */
static __attribute__((noinline)) uint32_t descend(uint32_t depth)
{
    volatile uint32_t pad[16];
    pad[depth % 16u] = depth;
    if (depth == UINT32_MAX) {
        return 0;   /* never: the guard stops it long before */
    }
    return descend(depth + 1u) + pad[depth % 16u];
}

bool hal_test_stack_overflow(void)
{
    return descend(0) == 0;   /* does not return: the guard faults */
}
#else
bool hal_test_stack_overflow(void)
{
    return false;
}
#endif
