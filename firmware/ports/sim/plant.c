/* Plant model of the sim port: integrates actuator motion and produces encoder counts. */
#include "ports/sim/plant.h"

#include <math.h>

plant_config_t plant_default_config(void)
{
    plant_config_t c = {
        .stroke_mm = 150.0,
        .speed_max_mm_s = 5.7,
        .tau_s = 0.05,
        .deadband = 0.08,
        .counts_per_mm = 20.0,
        .backlash_mm = 0.0,
        .noise_counts = 0.0,
        .start_mm = 75.0,  /* mid-stroke: a robot assembled straight, as homing by "current" assumes */
    };
    return c;
}

void plant_init(plant_t *plant, const plant_config_t *config, uint64_t seed)
{
    plant->config = *config;
    plant->rng = seed ? seed : 0x9E3779B97F4A7C15ull;
    for (int i = 0; i < HAL_MAX_CHANNELS; i++) {
        plant_actuator_t *a = &plant->act[i];
        a->motor_mm = config->start_mm;
        a->output_mm = config->start_mm;
        a->speed_mm_s = 0.0;
        a->duty = 0.0;
        /* Real counters power up at arbitrary values; start near the top so the firmware's
         * 16-bit wrap-around handling is exercised within the first few mm. */
        a->encoder_offset = 65000 - 1000 * i;
    }
}

void plant_set_duty(plant_t *plant, uint8_t channel, int16_t duty)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return;
    }
    double d = (double)duty / HAL_PWM_MAX;
    plant->act[channel].duty = d > 1.0 ? 1.0 : (d < -1.0 ? -1.0 : d);
}

static double target_speed(const plant_config_t *c, double duty)
{
    double magnitude = fabs(duty);
    if (magnitude <= c->deadband) {
        return 0.0;  /* static friction holds the motor */
    }
    double speed = c->speed_max_mm_s * (magnitude - c->deadband) / (1.0 - c->deadband);
    return duty > 0 ? speed : -speed;
}

void plant_step(plant_t *plant, double dt_s)
{
    const plant_config_t *c = &plant->config;
    /* Exact discretisation of the first-order lag, stable for any dt. */
    double alpha = 1.0 - exp(-dt_s / c->tau_s);
    for (int i = 0; i < HAL_MAX_CHANNELS; i++) {
        plant_actuator_t *a = &plant->act[i];
        a->speed_mm_s += (target_speed(c, a->duty) - a->speed_mm_s) * alpha;
        a->motor_mm += a->speed_mm_s * dt_s;
        if (a->motor_mm <= 0.0 || a->motor_mm >= c->stroke_mm) {
            a->motor_mm = a->motor_mm <= 0.0 ? 0.0 : c->stroke_mm;  /* hard end stop */
            a->speed_mm_s = 0.0;
        }
        double half_gap = c->backlash_mm / 2.0;
        if (a->motor_mm - a->output_mm > half_gap) {
            a->output_mm = a->motor_mm - half_gap;
        } else if (a->output_mm - a->motor_mm > half_gap) {
            a->output_mm = a->motor_mm + half_gap;
        }
    }
}

static double uniform_noise(plant_t *plant)
{
    /* xorshift64*: cheap, deterministic, good enough for count jitter. */
    plant->rng ^= plant->rng >> 12;
    plant->rng ^= plant->rng << 25;
    plant->rng ^= plant->rng >> 27;
    uint64_t r = plant->rng * 2685821657736338717ull;
    return (double)(r >> 11) / 9007199254740992.0 - 0.5;
}

uint16_t plant_encoder_count(plant_t *plant, uint8_t channel)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return 0;
    }
    plant_actuator_t *a = &plant->act[channel];
    double counts = a->motor_mm * plant->config.counts_per_mm;
    if (plant->config.noise_counts > 0.0) {
        counts += uniform_noise(plant) * plant->config.noise_counts;
    }
    int32_t quantized = (int32_t)floor(counts + 0.5) + a->encoder_offset;
    return (uint16_t)(uint32_t)quantized;  /* the timer counts modulo 2^16 */
}
