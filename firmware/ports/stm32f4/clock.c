/* Clock setup of the stm32f4 port: PLL from the external clock (or the internal oscillator
 * without one), every ready-bit wait bounded. */
#include "ports/stm32f4/clock.h"

#include "ports/stm32f4/board.h"

#define HSI_HZ 16000000u

/* PLL: VCO input = source / M = 2 MHz (the reference manual's recommendation for the least
 * jitter), VCO = 2 MHz * N, SYSCLK = VCO / 2, Q keeps the 48 MHz domain <= 48 MHz (USB is not
 * used). From the HSI: N = 168, 168 MHz, Q = 7 (48 MHz). From the HSE: N = 160, 160 MHz, Q = 7
 * (45.7 MHz). The HSI's 1 % is ample for 115200 baud and for the control loop, not for CAN. */
#define PLL_VCO_IN_HZ 2000000u
#define PLL_P 2u
#define PLL_Q 7u

/* A ready bit that has not come up after this many polls never will: PLL lock takes ~100 us,
 * each poll takes a few cycles at 16 MHz, so this is tens of milliseconds. */
#define CLOCK_POLL_LIMIT 200000u

static clock_tree_t tree = {HSI_HZ, HSI_HZ / 4u, HSI_HZ / 2u, false, false};

static bool wait_until_set(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    for (uint32_t i = 0; i < CLOCK_POLL_LIMIT; i++) {
        if ((*reg & mask) == value) {
            return true;
        }
    }
    return false;
}

/* The HSE on, bypassed (an external clock signal) or with its crystal; false if it never
 * becomes ready (no clock wired, solder bridges open): it is turned off again. */
static bool start_hse(void)
{
    if (BOARD_HSE_HZ == 0u) {
        return false;
    }
    RCC->CR &= ~(RCC_CR_HSEON | RCC_CR_HSEBYP);
    if (BOARD_HSE_BYPASS) {
        RCC->CR |= RCC_CR_HSEBYP;   /* HSEBYP may only be written while the HSE is off */
    }
    RCC->CR |= RCC_CR_HSEON;
    if (wait_until_set(&RCC->CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) {
        return true;
    }
    RCC->CR &= ~(RCC_CR_HSEON | RCC_CR_HSEBYP);
    return false;
}

static bool switch_to_pll(bool hse)
{
    RCC->CR |= RCC_CR_HSION;
    if (!wait_until_set(&RCC->CR, RCC_CR_HSIRDY, RCC_CR_HSIRDY)) {
        return false;
    }
    uint32_t source_hz = hse ? BOARD_HSE_HZ : HSI_HZ;
    uint32_t sysclk_hz = hse ? BOARD_SYSCLK_HSE_HZ : BOARD_SYSCLK_HZ;
    uint32_t m = source_hz / PLL_VCO_IN_HZ;
    uint32_t n = sysclk_hz * PLL_P / PLL_VCO_IN_HZ;
    RCC->CR &= ~RCC_CR_PLLON;  /* PLLCFGR may only be written while the PLL is off */
    RCC->PLLCFGR = (RCC->PLLCFGR & RCC_PLLCFGR_PLLR_MASK) | m | (n << 6) |
                   (((PLL_P / 2u) - 1u) << 16) | (PLL_Q << 24) |
                   (hse ? RCC_PLLCFGR_PLLSRC_HSE : 0u);
    RCC->CR |= RCC_CR_PLLON;
    if (!wait_until_set(&RCC->CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        return false;
    }
    /* 150-180 MHz at 2.7-3.6 V needs 5 flash wait states; the manual asks to read them back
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
    bool hse = start_hse();
    bool locked = switch_to_pll(hse);
    if (!locked && hse) {
        RCC->CFGR &= ~RCC_CFGR_SW_MASK;   /* the HSE came up but its PLL did not: try the HSI */
        hse = false;
        locked = switch_to_pll(false);
    }
    tree.pll_locked = locked;
    tree.from_hse = locked && hse;
    if (BOARD_CLOCK_FIXED_BY_EMULATOR) {
        /* QEMU ignores RCC (it reads 0, so "locked" is false) but clocks the CPU at 168 MHz. */
        tree.sysclk_hz = BOARD_SYSCLK_HZ;
    } else if (locked) {
        tree.sysclk_hz = tree.from_hse ? BOARD_SYSCLK_HSE_HZ : BOARD_SYSCLK_HZ;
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
