/* The host link of the stm32f4 port: MAVLink bytes over the USART or over CAN1, chosen at boot by LINK_PORT. */
#ifndef TDCR_STM32F4_LINK_PORT_H
#define TDCR_STM32F4_LINK_PORT_H

#include <stdbool.h>

/*
 * One image talks either way (docs/can.md, docs/hardware.md): LINK_PORT = 0 the USART (ST-LINK
 * virtual COM port on the Nucleo, USART1 under QEMU), 1 the CAN bus (CAN1 on PA11/PA12, the
 * byte stream carried by core/can_serial). Only one is ever active, so their buffers share RAM.
 * If CAN was chosen but cannot run (APB1 is not 42 MHz because the PLL failed, or the bxCAN
 * never leaves initialization: no transceiver or QEMU's stub), the link falls back to the USART
 * and says so in a STATUSTEXT, so the board stays reachable to fix LINK_PORT.
 */

typedef enum { LINK_PORT_SERIAL = 0, LINK_PORT_CAN = 1 } link_port_t;

/* After app_init (the parameters are loaded): start the link LINK_PORT names. Until then
 * hal_serial_write accepts nothing (the core keeps its frames queued). */
void link_port_start(void);

/* Main loop: move bytes and frames (serial: QEMU's polled transmit; CAN: bus-off recovery,
 * the bus, announcements, a node id assigned by the host, stored as CAN_NODE_ID). */
void link_port_poll(void);

#endif /* TDCR_STM32F4_LINK_PORT_H */
