/* Serial link of the stm32f4 port: one USART, interrupt-driven receive and transmit rings. */
#ifndef TDCR_STM32F4_SERIAL_H
#define TDCR_STM32F4_SERIAL_H

#include <stdint.h>

#include "ports/stm32f4/clock.h"

/* Ring sizes (powers of two). 115200 baud moves 11.5 bytes per millisecond, and the main loop
 * services both rings every iteration (at least every 1 ms control tick), so 256 bytes hold
 * ~22 ms of traffic each way. Transmit needs no more: the core keeps its own 2 KiB queue of
 * frames (core/link.h) and hands over what fits. */
#define SERIAL_RX_RING_BYTES 256u
#define SERIAL_TX_RING_BYTES 256u

void serial_init(const clock_tree_t *clocks);

/* Move queued bytes into the USART from the main loop, on boards whose USART raises no
 * transmit interrupt (QEMU); a no-op elsewhere. */
void serial_poll(void);

/* Bytes dropped because the receive ring was full, or lost by the USART (overrun/framing). */
uint32_t serial_rx_dropped(void);

#endif /* TDCR_STM32F4_SERIAL_H */
