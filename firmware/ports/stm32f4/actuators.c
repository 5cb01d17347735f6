/* Actuator channels of the stm32f4 port: hardware counters, or under QEMU the sim port's plant model. */
#include "ports/stm32f4/actuators.h"

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/quadrature.h"
#include "ports/stm32f4/motor.h"

#if BOARD_SIMULATED_PLANT
#include "ports/sim/plant.h"

/* QEMU has no encoder-mode timers, so the image carries the sim port's actuator model: the PWM
 * registers are still written (the drivers run unchanged), and the commanded duty also drives
 * the model, whose counts replace the timers'. The model (double precision, soft-float on this
 * FPU) runs only from these main-loop calls, never in an interrupt, advanced to the current time
 * before every change of duty and every read, so each duty acts exactly as long as it was set. */
#define PLANT_START_MM 10.0  /* off the retracted end stop, so homing has somewhere to go */

static plant_t plant;
static uint32_t plant_time_us;

static void plant_catch_up(void)
{
    uint32_t now = hal_micros();
    uint32_t elapsed = now - plant_time_us;
    if (elapsed != 0) {
        plant_step(&plant, (double)elapsed * 1e-6);
        plant_time_us = now;
    }
}
#endif

void actuators_init(const clock_tree_t *clocks)
{
    motor_init(clocks);
#if BOARD_SIMULATED_PLANT
    plant_config_t config = plant_default_config();
    config.start_mm = PLANT_START_MM;
    plant_init(&plant, &config, 1);
    plant_time_us = hal_micros();
#else
    quadrature_init();
#endif
}

/* The duty last commanded per channel (integers: read from the fault handler). */
static volatile int16_t commanded[HAL_MAX_CHANNELS];

void hal_pwm_set(uint8_t channel, int16_t duty)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return;
    }
    commanded[channel] = duty;
#if BOARD_SIMULATED_PLANT
    plant_catch_up();
    plant_set_duty(&plant, channel, duty);
#endif
    motor_set(channel, duty);
}

uint8_t actuators_driven(void)
{
#if BOARD_SIMULATED_PLANT
    /* QEMU's timers are stubs that read 0: the simulated actuators' duty is the output. */
    uint8_t driven = 0;
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        driven = (uint8_t)(driven + (commanded[ch] != 0));
    }
    return driven;
#else
    return motor_driven_count();
#endif
}

void actuators_cut(void)
{
    motor_all_off();
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        commanded[ch] = 0;
#if BOARD_SIMULATED_PLANT
        plant.act[ch].duty = 0.0;   /* QEMU only: the emulated motors stop with the PWM */
#endif
    }
}

uint16_t hal_encoder_count(uint8_t channel)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return 0;
    }
#if BOARD_SIMULATED_PLANT
    plant_catch_up();
    return plant_encoder_count(&plant, channel);
#else
    return quadrature_read(channel);
#endif
}
