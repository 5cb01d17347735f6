/* Serial link of the stm32f4 port: USART2 (Nucleo ST-LINK VCP) or USART1 (QEMU) with ring buffers. */
#include "ports/stm32f4/serial.h"

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/gpio.h"

#define RX_MASK (SERIAL_RX_RING_BYTES - 1u)
#define TX_MASK (SERIAL_TX_RING_BYTES - 1u)

/* The rings, owned by link_port.c (they share RAM with the CAN link's buffers). Single producer,
 * single consumer: the interrupt writes rx_head and reads tx_tail, the main loop the other two.
 * Indices run freely and are masked on use, so head - tail is the fill. Set before the USART
 * interrupt is enabled, never changed after. */
static serial_rings_t *rings;
#define ring (*rings)

#define USART BOARD_SERIAL_USART

void serial_init(const clock_tree_t *clocks, serial_rings_t *storage)
{
    rings = storage;
    *rings = (serial_rings_t){0};
    uint32_t bus_hz;
    pin_t tx, rx;
    if (BOARD_SERIAL_ON_APB2) {
        RCC->APB2ENR |= RCC_APB2ENR_USART1;
        bus_hz = clocks->apb2_hz;
        tx = (pin_t){GPIOA, 9, 7};
        rx = (pin_t){GPIOA, 10, 7};
    } else {
        RCC->APB1ENR |= RCC_APB1ENR_USART2;
        bus_hz = clocks->apb1_hz;
        tx = (pin_t){GPIOA, 2, 7};
        rx = (pin_t){GPIOA, 3, 7};
    }
    (void)RCC->APB1ENR;
    gpio_configure(&tx, PIN_ALTERNATE);
    gpio_configure(&rx, PIN_ALTERNATE_PULL_UP);
    /* 16x oversampling: BRR holds bus_hz / baud in 12.4 fixed point, rounded. */
    USART->BRR = (bus_hz + BOARD_SERIAL_BAUD / 2u) / BOARD_SERIAL_BAUD;
    USART->CR2 = 0;
    USART->CR3 = 0;
    USART->CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR[BOARD_SERIAL_IRQN] = (uint8_t)(IRQ_PRIORITY_SERIAL << 4);
    NVIC_ISER(BOARD_SERIAL_IRQN / 32u) = 1u << (BOARD_SERIAL_IRQN % 32u);
}

static void serial_irq(void)
{
    uint32_t status = USART->SR;
    if (status & (USART_SR_RXNE | USART_SR_ORE | USART_SR_FE | USART_SR_NF | USART_SR_PE)) {
        uint8_t byte = (uint8_t)USART->DR;  /* reading SR then DR also clears the error flags */
        if (status & (USART_SR_ORE | USART_SR_FE | USART_SR_PE)) {
            ring.rx_dropped = ring.rx_dropped + 1u;  /* ORE: at least one earlier byte is gone */
        }
        if (!(status & (USART_SR_FE | USART_SR_PE))) {
            uint32_t head = ring.rx_head;
            if (head - ring.rx_tail < SERIAL_RX_RING_BYTES) {
                ring.rx[head & RX_MASK] = byte;
                ring.rx_head = head + 1u;
            } else {
                ring.rx_dropped = ring.rx_dropped + 1u;
            }
        }
    }
    if ((status & USART_SR_TXE) && (USART->CR1 & USART_CR1_TXEIE)) {
        uint32_t tail = ring.tx_tail;
        if (tail != ring.tx_head) {
            USART->DR = ring.tx[tail & TX_MASK];
            ring.tx_tail = tail + 1u;
        } else {
            USART->CR1 &= ~USART_CR1_TXEIE;  /* nothing left: stop asking */
        }
    }
}

void USART1_IRQHandler(void)
{
    serial_irq();
}

void USART2_IRQHandler(void)
{
    serial_irq();
}

void serial_poll(void)
{
#if BOARD_SERIAL_TX_POLLED
    /* QEMU's USART sends a written byte at once and keeps TXE set, but never interrupts on it. */
    while (ring.tx_tail != ring.tx_head && (USART->SR & USART_SR_TXE)) {
        USART->DR = ring.tx[ring.tx_tail & TX_MASK];
        ring.tx_tail = ring.tx_tail + 1u;
    }
#endif
}

uint32_t serial_rx_dropped(void)
{
    return rings != NULL ? ring.rx_dropped : 0u;
}

size_t serial_read(uint8_t *buf, size_t max)
{
    size_t n = 0;
    uint32_t tail = ring.rx_tail;
    uint32_t head = ring.rx_head;
    while (n < max && tail != head) {
        buf[n++] = ring.rx[tail & RX_MASK];
        tail++;
    }
    compiler_barrier();  /* the bytes are copied out before the interrupt may reuse the slots */
    ring.rx_tail = tail;
    return n;
}

size_t serial_write(const uint8_t *buf, size_t len)
{
    size_t n = 0;
    uint32_t head = ring.tx_head;
    uint32_t room = SERIAL_TX_RING_BYTES - (head - ring.tx_tail);
    while (n < len && n < room) {
        ring.tx[(head + n) & TX_MASK] = buf[n];
        n++;
    }
    compiler_barrier();  /* the bytes are in place before the interrupt may see them */
    ring.tx_head = head + n;
    if (n > 0) {
#if BOARD_SERIAL_TX_POLLED
        serial_poll();
#else
        USART->CR1 |= USART_CR1_TXEIE;
#endif
    }
    return n;
}
