/* Serial link of the stm32f4 port: one USART, interrupt-driven receive and transmit rings. */
#ifndef TDCR_STM32F4_SERIAL_H
#define TDCR_STM32F4_SERIAL_H

#include <stddef.h>
#include <stdint.h>

#include "ports/stm32f4/clock.h"

/* Ring sizes (powers of two). 115200 baud moves 11.5 bytes per millisecond, and the main loop
 * services both rings every iteration (at least every 1 ms control tick), so 256 bytes hold
 * ~22 ms of traffic each way. Transmit needs no more: the core keeps its own 2 KiB queue of
 * frames (core/link.h) and hands over what fits. */
#define SERIAL_RX_RING_BYTES 256u
#define SERIAL_TX_RING_BYTES 256u

typedef struct {
    volatile uint8_t rx[SERIAL_RX_RING_BYTES];
    volatile uint8_t tx[SERIAL_TX_RING_BYTES];
    volatile uint32_t rx_head, rx_tail;
    volatile uint32_t tx_head, tx_tail;
    volatile uint32_t rx_dropped;
} serial_rings_t;

/* Enable the USART with its receive interrupt, the rings in storage (emptied here). */
void serial_init(const clock_tree_t *clocks, serial_rings_t *storage);

/* The link's bytes (link_port.c routes hal_serial_read/write here when LINK_PORT = 0). */
size_t serial_read(uint8_t *buf, size_t max);
size_t serial_write(const uint8_t *buf, size_t len);

/* Move queued bytes into the USART from the main loop, on boards whose USART raises no
 * transmit interrupt (QEMU); a no-op elsewhere. */
void serial_poll(void);

/* Bytes dropped because the receive ring was full, or lost by the USART (overrun/framing). */
uint32_t serial_rx_dropped(void);

#endif /* TDCR_STM32F4_SERIAL_H */
