/* bxCAN bit timing of the stm32f4 port, hardware-free: the best BTR for a bit rate from the APB1
 * clock, and the oscillator tolerance it leaves (unit-tested on the host, test_stm32f4_logic). */
#ifndef TDCR_STM32F4_CAN_TIMING_H
#define TDCR_STM32F4_CAN_TIMING_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    uint16_t prescaler;        /* APB1 clocks per time quantum (BRP + 1), 1..1024           */
    uint8_t tseg1;             /* time quanta before the sample point, after sync (TS1 + 1)  */
    uint8_t tseg2;             /* time quanta after the sample point (TS2 + 1)               */
    uint8_t sjw;               /* resynchronization jump width, quanta (SJW + 1)             */
    uint8_t quanta;            /* per bit: 1 + tseg1 + tseg2                                 */
    uint16_t sample_permille;  /* sample point, per mille of the bit                         */
    uint32_t tolerance_ppm;    /* oscillator tolerance df this timing allows each node       */
} can_timing_t;

/* The exact-rate timing from clock_hz with sjw >= sjw_min whose sample point is the closest to
 * target_permille (ties: the larger tolerance). bxCAN limits (RM0390 30.7.7): tseg1 1..16,
 * tseg2 1..8, sjw 1..4 and <= tseg2. False if no such timing exists. */
bool can_timing_plan(uint32_t clock_hz, uint32_t bitrate, uint16_t target_permille,
                     uint8_t sjw_min, can_timing_t *out);

/* The CAN_BTR value of a timing (mode bits 0: normal operation). */
uint32_t can_timing_btr(const can_timing_t *t);

/* The clock tolerance of a timing (ISO 11898-1 / Bosch "The Configuration of the CAN Bit
 * Timing"): df <= SJW / (20 NBT) and df <= min(PS1, PS2) / (2 (13 NBT - PS2)); bxCAN's TS1 holds
 * the propagation segment and PS1, and this assumes the propagation delay leaves PS1 >= PS2
 * (docs/can.md). In ppm, rounded down. */
uint32_t can_timing_tolerance_ppm(uint8_t quanta, uint8_t tseg2, uint8_t sjw);

#endif /* TDCR_STM32F4_CAN_TIMING_H */
