/* Plant model of the sim port: DC-motor linear actuators with lead screw, hall encoder, end stops. */
#ifndef TDCR_SIM_PLANT_H
#define TDCR_SIM_PLANT_H

#include <stdint.h>

#include "hal/hal.h"

/*
 * Per actuator: the commanded duty sets a target speed through a static-friction deadband
 * (below it the motor does not turn), the speed follows it with a first-order lag, the motor
 * position is clamped by hard end stops, the output (cable side) follows the motor through an
 * optional backlash gap, and the hall encoder on the motor counts quadrature edges at
 * counts_per_mm (quantized), with optional count noise. Deterministic for a given seed.
 */
typedef struct {
    double stroke_mm;        /* hard end stops at 0 and stroke_mm                     */
    double speed_max_mm_s;   /* speed at full duty (the seed's actuators: 5.7 mm/s)   */
    double tau_s;            /* first-order speed response time constant             */
    double deadband;         /* |duty| fraction below which the motor does not turn  */
    double counts_per_mm;    /* quadrature edges per mm                               */
    double backlash_mm;      /* gap between motor and output; 0 = none                */
    double noise_counts;     /* peak-to-peak random count jitter; 0 = none            */
    double start_mm;         /* motor position at power-up                            */
} plant_config_t;

typedef struct {
    double motor_mm;         /* motor-side position (what the encoder sees)           */
    double output_mm;        /* output-side position (what moves the cable)           */
    double speed_mm_s;
    double duty;             /* -1..1                                                 */
    int32_t encoder_offset;  /* hardware counter value at motor_mm = 0                */
} plant_actuator_t;

typedef struct {
    plant_config_t config;
    plant_actuator_t act[HAL_MAX_CHANNELS];
    uint64_t rng;            /* xorshift state for the count noise                    */
} plant_t;

/* Defaults matching the seed's actuators (150 mm, 5.7 mm/s). */
plant_config_t plant_default_config(void);

void plant_init(plant_t *plant, const plant_config_t *config, uint64_t seed);

/* Commanded duty of one channel, -HAL_PWM_MAX..HAL_PWM_MAX. */
void plant_set_duty(plant_t *plant, uint8_t channel, int16_t duty);

/* Advance every actuator by dt seconds. */
void plant_step(plant_t *plant, double dt_s);

/* The 16-bit hardware counter of a channel as the board's timer would show it. */
uint16_t plant_encoder_count(plant_t *plant, uint8_t channel);

#endif /* TDCR_SIM_PLANT_H */
