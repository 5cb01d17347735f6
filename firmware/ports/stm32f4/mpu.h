/* Stack guard of the stm32f4 port: an MPU region without access at the bottom of the stack. */
#ifndef TDCR_STM32F4_MPU_H
#define TDCR_STM32F4_MPU_H

/* Make the stack's lowest STACK_GUARD_BYTES (the linker script's _stack_guard) inaccessible and
 * enable the MPU with the default memory map for everything else. From then on a stack overflow
 * faults at its first push into the guard; the fault entry (startup.c) moves the stack pointer
 * to the top of the stack, cuts the outputs and resets with HAL_RESET_FAULT. */
void mpu_guard_stack(void);

#endif /* TDCR_STM32F4_MPU_H */
