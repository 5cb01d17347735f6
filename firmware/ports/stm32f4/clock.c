/* Clock setup of the stm32f4 port: PLL from the internal oscillator, every ready-bit wait bounded. */
#include "ports/stm32f4/clock.h"

#include "ports/stm32f4/board.h"

#define HSI_HZ 16000000u

/* PLL: VCO input = HSI / M = 2 MHz, VCO = 2 MHz * N = 336 MHz, SYSCLK = VCO / P = 168 MHz,
 * USB/SDIO clock = VCO / Q = 48 MHz. The HSI is used (not the Nucleo's 8 MHz ST-LINK MCO) so
 * the same code runs on any F405/F446 board without solder-bridge assumptions; its 1 % accuracy
 * is ample for 115200 baud and for the control loop's timing. */
#define PLL_M 8u
#define PLL_N 168u
#define PLL_P 2u
#define PLL_Q 7u

/* A ready bit that has not come up after this many polls never will: PLL lock takes ~100 us,
 * each poll takes a few cycles at 16 MHz, so this is tens of milliseconds. */
#define CLOCK_POLL_LIMIT 200000u

static clock_tree_t tree = {HSI_HZ, HSI_HZ / 4u, HSI_HZ / 2u, false};

static bool wait_until_set(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    for (uint32_t i = 0; i < CLOCK_POLL_LIMIT; i++) {
        if ((*reg & mask) == value) {
            return true;
        }
    }
    return false;
}

static bool switch_to_pll(void)
{
    RCC->CR |= RCC_CR_HSION;
    if (!wait_until_set(&RCC->CR, RCC_CR_HSIRDY, RCC_CR_HSIRDY)) {
        return false;
    }
    RCC->CR &= ~RCC_CR_PLLON;  /* PLLCFGR may only be written while the PLL is off */
    RCC->PLLCFGR = (RCC->PLLCFGR & RCC_PLLCFGR_PLLR_MASK) | PLL_M | (PLL_N << 6) |
                   (((PLL_P / 2u) - 1u) << 16) | (PLL_Q << 24);  /* PLLSRC = 0: HSI */
    RCC->CR |= RCC_CR_PLLON;
    if (!wait_until_set(&RCC->CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        return false;
    }
    /* 168 MHz at 2.7-3.6 V needs 5 flash wait states; the manual asks to read them back
     * before raising the clock. */
    FLASH->ACR = FLASH_ACR_LATENCY_5WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    if (!wait_until_set(&FLASH->ACR, 0xFu, FLASH_ACR_LATENCY_5WS)) {
        return false;
    }
    RCC->CFGR = (RCC->CFGR & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_PLL;
    return wait_until_set(&RCC->CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL);
}

const clock_tree_t *clock_init(void)
{
    /* Bus dividers first, so APB1 never exceeds its 45 MHz limit on the way up. */
    RCC->CFGR = (RCC->CFGR & ~((7u << 10) | (7u << 13) | (0xFu << 4))) | RCC_CFGR_PPRE1_DIV4 |
                RCC_CFGR_PPRE2_DIV2;
    bool locked = switch_to_pll();
    tree.pll_locked = locked;
    if (locked || BOARD_CLOCK_FIXED_BY_EMULATOR) {
        /* QEMU ignores RCC (it reads 0, so "locked" is false) but clocks the CPU at 168 MHz. */
        tree.sysclk_hz = BOARD_SYSCLK_HZ;
    } else {
        RCC->CFGR &= ~RCC_CFGR_SW_MASK;  /* back to the HSI; it is what we run on */
        tree.sysclk_hz = HSI_HZ;
    }
    tree.apb1_hz = tree.sysclk_hz / 4u;
    tree.apb2_hz = tree.sysclk_hz / 2u;
    return &tree;
}

const clock_tree_t *clock_tree(void)
{
    return &tree;
}
