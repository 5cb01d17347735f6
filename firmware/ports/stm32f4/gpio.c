/* Pin configuration of the stm32f4 port: one register write sequence per pin, no read-back waits. */
#include "ports/stm32f4/gpio.h"

#define MODER_INPUT 0u
#define MODER_OUTPUT 1u
#define MODER_ALTERNATE 2u
#define PUPDR_NONE 0u
#define PUPDR_PULL_UP 1u
#define OSPEEDR_HIGH 2u      /* 50 MHz class: clean 20 kHz PWM edges without ringing */

void gpio_clocks_enable(void)
{
    RCC->AHB1ENR |= RCC_AHB1ENR_GPIOA | RCC_AHB1ENR_GPIOB | RCC_AHB1ENR_GPIOC;
    (void)RCC->AHB1ENR;  /* the manual's two-cycle delay before the port may be written */
}

static void set_field(volatile uint32_t *reg, unsigned shift, uint32_t width_mask, uint32_t value)
{
    *reg = (*reg & ~(width_mask << shift)) | (value << shift);
}

void gpio_configure(const pin_t *pin, pin_mode_t mode)
{
    gpio_regs_t *port = pin->port;
    unsigned two_bit = 2u * pin->pin;
    if (mode == PIN_OUTPUT) {
        port->BSRR = 1u << (pin->pin + 16u);  /* drive low before the pin becomes an output */
    }
    if (mode == PIN_ALTERNATE || mode == PIN_ALTERNATE_PULL_UP) {
        set_field(&port->AFR[pin->pin / 8u], 4u * (pin->pin % 8u), 0xFu, pin->af);
    }
    bool pull_up = (mode == PIN_INPUT_PULL_UP || mode == PIN_ALTERNATE_PULL_UP);
    set_field(&port->PUPDR, two_bit, 3u, pull_up ? PUPDR_PULL_UP : PUPDR_NONE);
    set_field(&port->OSPEEDR, two_bit, 3u, OSPEEDR_HIGH);
    port->OTYPER &= ~(1u << pin->pin);
    uint32_t moder = MODER_INPUT;
    if (mode == PIN_OUTPUT) {
        moder = MODER_OUTPUT;
    } else if (mode == PIN_ALTERNATE || mode == PIN_ALTERNATE_PULL_UP) {
        moder = MODER_ALTERNATE;
    }
    set_field(&port->MODER, two_bit, 3u, moder);
}

void gpio_write(const pin_t *pin, bool high)
{
    pin->port->BSRR = high ? (1u << pin->pin) : (1u << (pin->pin + 16u));
}
