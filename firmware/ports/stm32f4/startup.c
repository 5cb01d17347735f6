/* Startup of the stm32f4 port: vector table, RAM initialisation, FPU enable, fault handling. */
#include <stdint.h>

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/regs.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/mpu.h"

/* Linker script symbols (stm32f4_sections.ld). */
extern uint32_t _sstack, _estack;
extern uint32_t _sidata, _sdata, _edata;   /* .data (and .ramfunc): load address, run range */
extern uint32_t _sbss, _ebss;

int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);
void USART2_IRQHandler(void);
void CAN1_TX_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);
void CAN1_SCE_IRQHandler(void);

/* Exceptions and interrupts the port does not use end in Default_Handler, which treats them
 * as a fault: an unexpected interrupt means the firmware is not what we think it is. */
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void SVC_Handler(void) __attribute__((weak, alias("Default_Handler")));
void DebugMon_Handler(void) __attribute__((weak, alias("Default_Handler")));
void PendSV_Handler(void) __attribute__((weak, alias("Default_Handler")));

#define CORE_EXCEPTIONS 16
#define DEVICE_IRQS 97   /* STM32F446 (the F405 has 82; the extra entries are never fetched) */

typedef void (*vector_t)(void);

/* Ranges fill the defaults first, then single entries override them: that is the point here. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Woverride-init"
__attribute__((section(".isr_vector"), used))
const vector_t vector_table[CORE_EXCEPTIONS + DEVICE_IRQS] = {
    [0] = (vector_t)&_estack,
    [1] = Reset_Handler,
    [2] = NMI_Handler,
    [3] = HardFault_Handler,
    [4] = MemManage_Handler,
    [5] = BusFault_Handler,
    [6] = UsageFault_Handler,
    [7 ... 10] = Default_Handler,   /* reserved */
    [11] = SVC_Handler,
    [12] = DebugMon_Handler,
    [13] = Default_Handler,         /* reserved */
    [14] = PendSV_Handler,
    [15] = SysTick_Handler,
    [CORE_EXCEPTIONS ... CORE_EXCEPTIONS + DEVICE_IRQS - 1] = Default_Handler,
    [CORE_EXCEPTIONS + USART1_IRQN] = USART1_IRQHandler,
    [CORE_EXCEPTIONS + USART2_IRQN] = USART2_IRQHandler,
    [CORE_EXCEPTIONS + CAN1_TX_IRQN] = CAN1_TX_IRQHandler,   /* link_port.c (LINK_PORT = 1) */
    [CORE_EXCEPTIONS + CAN1_RX0_IRQN] = CAN1_RX0_IRQHandler,
    [CORE_EXCEPTIONS + CAN1_SCE_IRQN] = CAN1_SCE_IRQHandler,
};
#pragma GCC diagnostic pop

/* Fill the stack below this function's frame with a pattern: the lowest word that no longer
 * holds it marks how deep the stack ever grew since the reset. A debugger reads it (QEMU's
 * monitor in tests/qemu), so the 4 KiB reservation is checked against real use. */
#define STACK_PAINT 0x5354414Bu   /* "STAK" */

static void paint_stack(void)
{
    uintptr_t sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    volatile uint32_t *end = (volatile uint32_t *)(sp - 64u);   /* well below this frame */
    for (volatile uint32_t *p = &_sstack; p < end; p++) {
        *p = STACK_PAINT;
    }
}

void Reset_Handler(void)
{
    /* Full access to the FPU (CP10/CP11) before any code that may use it. */
    SCB_CPACR |= SCB_CPACR_CP10_CP11_FULL;
    dsb();
    isb();
    SCB->VTOR = (uint32_t)vector_table;

    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0;
    }
    paint_stack();
    mpu_guard_stack();
    main();
    for (;;) {
    }
}

/* A fault leaves the CPU in an unknown state: stop the actuators and reset, reporting
 * HAL_RESET_FAULT. The stack may be what failed (an overflow into the MPU guard, mpu.c), so the
 * handler first moves the stack pointer to the top of the stack (nothing on the stack is needed
 * any more), then cuts the outputs: the PWM and the drivers' enable line are off within
 * microseconds of the fault, not when the watchdog fires. */
__attribute__((noreturn, used)) static void fault_cut_and_reset(void)
{
    reset_now(HAL_RESET_FAULT);
}

__attribute__((naked)) void HardFault_Handler(void)
{
    __asm volatile("ldr r0, =_estack\n\t"
                   "msr msp, r0\n\t"
                   "b fault_cut_and_reset\n\t");
}

void Default_Handler(void)
{
    reset_now(HAL_RESET_UNKNOWN);
}
