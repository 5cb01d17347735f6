/* Board selection of the stm32f4 port: what differs between the Nucleo-F446RE and QEMU's netduinoplus2. */
#ifndef TDCR_STM32F4_BOARD_H
#define TDCR_STM32F4_BOARD_H

/*
 * The release image targets the Nucleo-F446RE. The QEMU image (built with -DTDCR_BOARD_QEMU)
 * runs the same drivers on QEMU 7.2's netduinoplus2 (an STM32F405), whose emulation differs from
 * silicon in ways the port must know about (measured, see docs/hardware.md):
 *  - RCC and the FLASH interface are stubs reading 0: the PLL never reports lock, yet the CPU and
 *    SysTick run at a fixed 168 MHz, so the clock code trusts the configured frequency;
 *  - the USART raises RXNE interrupts but never TXE ones, so transmit is drained from the main loop;
 *  - TIM2-5 are plain up-counters, TIM1/TIM8 are stubs: encoder counts come from the plant model
 *    (the hardware encoder timers are left unconfigured)
 *    (firmware/ports/sim/plant.c) linked into the image, driven by the commanded duties;
 *  - flash is read-only: parameter pages live in RAM that survives a reset (not a power cycle);
 *  - SysTick interrupts come from a host timer, late or merged when the host is busy, so
 *    microseconds are read from TIM5, which QEMU computes from its clock (1 GHz timer clock);
 *  - TIM2-5 compute their update interrupt's time wrongly (at about twice the emulator's clock,
 *    hw/timer/stm32f2xx_timer.c), and TIM6/7 are stubs: the control tick runs from SysTick on
 *    both boards;
 *  - the IWDG is a stub: a SysTick-driven stand-in with the same timeout resets a hung loop;
 *  - the unique-id area at 0x1FFF7A10 is unmapped (reading it faults): the id is synthetic.
 */

#include "ports/stm32f4/regs.h"

/* The external clock (HSE) the CAN bus needs (docs/can.md: the HSI's 1 % is out of the CAN
 * bit timing's tolerance). The Nucleo-64 takes the ST-LINK's 8 MHz MCO on PH0 in bypass mode:
 * that needs SB55 off, SB16 and SB50 on (UM1724 6.7.1, "MCO from ST-LINK"; check the board
 * revision, docs/firmware.md). A board with an 8 MHz crystal builds with -DBOARD_HSE_BYPASS=0.
 * BOARD_HSE_HZ 0: no HSE, the PLL runs from the HSI (QEMU ignores RCC anyway). */
#ifndef BOARD_HSE_HZ
#if defined(TDCR_BOARD_QEMU)
#define BOARD_HSE_HZ 0u
#else
#define BOARD_HSE_HZ 8000000u
#endif
#endif
#ifndef BOARD_HSE_BYPASS
#define BOARD_HSE_BYPASS 1
#endif

/* SYSCLK: 168 MHz from the HSI (and what QEMU runs at), 160 MHz from the HSE, so that APB1 is
 * 40 MHz: 20 quanta of 50 ns per 1 Mbit/s CAN bit (42 MHz allows no sample point near 87.5 %
 * with SJW >= 3; can_timing.c). */
#define BOARD_SYSCLK_HZ 168000000u
#define BOARD_SYSCLK_HSE_HZ 160000000u
#define BOARD_SERIAL_BAUD 115200u   /* the host link's default (host/tdcr/link/channel.py) */

#if defined(TDCR_BOARD_QEMU)
#define BOARD_SERIAL_USART USART1   /* QEMU's -serial is USART1 */
#define BOARD_SERIAL_IRQN USART1_IRQN
#define BOARD_SERIAL_ON_APB2 1
#define BOARD_CLOCK_FIXED_BY_EMULATOR 1
#define BOARD_SERIAL_TX_POLLED 1
#define BOARD_SIMULATED_PLANT 1
#define BOARD_MICROS_FROM_TIM5 1
#define BOARD_FLASH_IN_RAM 1
#define BOARD_WATCHDOG_EMULATED 1
#define BOARD_UID_SYNTHETIC 1
#define BOARD_EMULATOR_TIMER_HZ 1000000000u   /* QEMU computes TIM2-5 from its clock at 1 GHz */
#else
#define BOARD_SERIAL_USART USART2   /* PA2/PA3, wired to the ST-LINK virtual COM port */
#define BOARD_SERIAL_IRQN USART2_IRQN
#define BOARD_SERIAL_ON_APB2 0
#define BOARD_CLOCK_FIXED_BY_EMULATOR 0
#define BOARD_SERIAL_TX_POLLED 0
#define BOARD_SIMULATED_PLANT 0
#define BOARD_MICROS_FROM_TIM5 0
#define BOARD_FLASH_IN_RAM 0
#define BOARD_WATCHDOG_EMULATED 0
#define BOARD_UID_SYNTHETIC 0
#endif

/* Safety lines (docs/hardware.md). The e-stop input is active low with the internal pull-up:
 * on the Nucleo it is PC13, the blue USER button B1 (which has its own pull-up and pulls the
 * pin low when pressed), so the board stops by its button out of the box and an external
 * normally-open e-stop button to GND goes in parallel on CN7 pin 23. QEMU's GPIO is a stub that
 * reads 0, which would read as "pressed": its configuration says no e-stop is wired. A board
 * built without one sets -DBOARD_ESTOP_WIRED=0. The drivers' enable output (high = enabled) is
 * PB10 (D6), low in reset through the board's pull-down (a 10 kOhm to GND, as on the PWM lines). */
#ifndef BOARD_ESTOP_WIRED
#if defined(TDCR_BOARD_QEMU)
#define BOARD_ESTOP_WIRED 0
#else
#define BOARD_ESTOP_WIRED 1
#endif
#endif
#define BOARD_ESTOP_PORT GPIOC
#define BOARD_ESTOP_PIN 13
#define BOARD_DRIVER_ENABLE_PORT GPIOB
#define BOARD_DRIVER_ENABLE_PIN 10

/* Interrupt priorities (0 = most urgent, 15 = least; 4 bits implemented). The control tick runs
 * in the SysTick handler and preempts the link: its start jitter is then the longest section
 * that masks it (hal_lock), not the link's processing. It never loses a received byte: a tick
 * (measured by make bench, well under 50 us at 168 MHz) is shorter than one byte at 115200 baud
 * (87 us; the USART holds one byte besides the one arriving) and than the bxCAN FIFO's three
 * frames (>= 141 us at 1 Mbit/s). Real-board check: docs/firmware.md. */
#define IRQ_PRIORITY_SYSTICK 2
#define IRQ_PRIORITY_SERIAL 4

#endif /* TDCR_STM32F4_BOARD_H */
