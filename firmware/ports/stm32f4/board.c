/* The stm32f4 port's hal_init, reboot, reset cause and unique id: the board brought up in order. */
#include <string.h>

#include "hal/hal.h"
#include "ports/stm32f4/actuators.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/clock.h"
#include "ports/stm32f4/flash.h"
#include "ports/stm32f4/gpio.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/safety_io.h"
#include "ports/stm32f4/systick.h"
#include "ports/stm32f4/watchdog.h"

void hal_init(void)
{
    __asm volatile("cpsid i" ::: "memory");
    const clock_tree_t *clocks = clock_init();
    systick_init(clocks->sysclk_hz);
    gpio_clocks_enable();
    safety_io_init();         /* drivers disabled first */
    actuators_init(clocks);   /* outputs at 0 before anything else can command them */
    /* The link (USART or CAN) starts after the parameters are loaded: link_port_start(). */
    param_flash_init();
    watchdog_start();
    __asm volatile("cpsie i" ::: "memory");
}

void hal_reboot(void)
{
    reset_now(HAL_RESET_SOFTWARE);
}

hal_reset_cause_t hal_reset_cause(void)
{
    return reset_cause();
}

void hal_unique_id(uint8_t out[HAL_UNIQUE_ID_BYTES])
{
#if BOARD_UID_SYNTHETIC
    /* QEMU maps nothing at the id's address (a read faults): a fixed, recognisable id. */
    static const uint8_t qemu_id[HAL_UNIQUE_ID_BYTES] = {'T', 'D', 'C', 'R', 'Q', 'E',
                                                         'M', 'U', 'F', '4', '0', '5'};
    memcpy(out, qemu_id, HAL_UNIQUE_ID_BYTES);
#else
    memcpy(out, (const void *)DEVICE_UID_ADDRESS, HAL_UNIQUE_ID_BYTES);
#endif
}
