/* The stm32f4 port's hal_estop_input and hal_driver_enable: two GPIOs (pins in board.h). */
#include "ports/stm32f4/safety_io.h"

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/gpio.h"

static const pin_t driver_enable = {BOARD_DRIVER_ENABLE_PORT, BOARD_DRIVER_ENABLE_PIN, 0};
#if BOARD_ESTOP_WIRED
static const pin_t estop = {BOARD_ESTOP_PORT, BOARD_ESTOP_PIN, 0};
#endif

void safety_io_init(void)
{
    gpio_configure(&driver_enable, PIN_OUTPUT);   /* driven low before it becomes an output */
#if BOARD_ESTOP_WIRED
    gpio_configure(&estop, PIN_INPUT_PULL_UP);
#endif
}

void safety_io_drivers_off(void)
{
    gpio_write(&driver_enable, false);
}

bool hal_estop_input(void)
{
#if BOARD_ESTOP_WIRED
    /* Active low: the button (normally open, to GND) pulls the pin down against the pull-up.
     * No debounce: the first low sample stops, which is what a bouncing contact should do. */
    return (estop.port->IDR & (1u << estop.pin)) == 0u;
#else
    return false;   /* not wired on this board (board.h): never read a floating pin */
#endif
}

void hal_driver_enable(bool on)
{
    gpio_write(&driver_enable, on);
}
