/* STM32F405/F446 and Cortex-M4 registers the port uses (RM0090, RM0390, PM0214), nothing more. */
#ifndef TDCR_STM32F4_REGS_H
#define TDCR_STM32F4_REGS_H

#include <stdint.h>

/*
 * Written from the reference manuals for this project (no vendor headers are available here).
 * Only the registers and bits the port touches are named; the F405 and the F446 share every one
 * of them at the same address. Struct layouts follow the manuals' register maps, with reserved
 * words padded so each field lands on its documented offset.
 */

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* ---- Cortex-M4 core peripherals ---- */

typedef struct {
    volatile uint32_t CTRL, LOAD, VAL, CALIB;
} systick_regs_t;
#define SYSTICK ((systick_regs_t *)0xE000E010u)
#define SYSTICK_CTRL_ENABLE (1u << 0)
#define SYSTICK_CTRL_TICKINT (1u << 1)
#define SYSTICK_CTRL_CLKSOURCE_CPU (1u << 2)

typedef struct {
    volatile uint32_t CPUID, ICSR, VTOR, AIRCR, SCR, CCR;
    volatile uint8_t SHP[12];   /* system handler priorities, exception 4 at index 0 */
    volatile uint32_t SHCSR, CFSR, HFSR, DFSR, MMFAR, BFAR;
} scb_regs_t;
#define SCB ((scb_regs_t *)0xE000ED00u)
#define SCB_ICSR_PENDSTSET (1u << 26)
#define SCB_ICSR_PENDSTCLR (1u << 25)
#define SCB_AIRCR_VECTKEY (0x05FAu << 16)
#define SCB_AIRCR_SYSRESETREQ (1u << 2)
#define SCB_SHP_SYSTICK 11      /* SysTick is exception 15 */
#define SCB_CPACR REG32(0xE000ED88u)
#define SCB_CPACR_CP10_CP11_FULL (0xFu << 20)

#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n))
#define NVIC_IPR ((volatile uint8_t *)0xE000E400u)

/* ---- RCC (reset and clock control) ---- */

typedef struct {
    volatile uint32_t CR, PLLCFGR, CFGR, CIR;
    volatile uint32_t AHB1RSTR, AHB2RSTR, AHB3RSTR, reserved0;
    volatile uint32_t APB1RSTR, APB2RSTR, reserved1[2];
    volatile uint32_t AHB1ENR, AHB2ENR, AHB3ENR, reserved2;
    volatile uint32_t APB1ENR, APB2ENR, reserved3[2];
    volatile uint32_t AHB1LPENR, AHB2LPENR, AHB3LPENR, reserved4;
    volatile uint32_t APB1LPENR, APB2LPENR, reserved5[2];
    volatile uint32_t BDCR, CSR;
} rcc_regs_t;
#define RCC ((rcc_regs_t *)0x40023800u)

#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSIRDY (1u << 1)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_HSEBYP (1u << 18)
#define RCC_PLLCFGR_PLLSRC_HSE (1u << 22)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_PLLCFGR_PLLR_MASK (7u << 28)     /* F446 only; reserved (kept) on the F405 */
#define RCC_CFGR_SW_MASK (3u << 0)
#define RCC_CFGR_SW_PLL (2u << 0)
#define RCC_CFGR_SWS_MASK (3u << 2)
#define RCC_CFGR_SWS_PLL (2u << 2)
#define RCC_CFGR_PPRE1_DIV4 (5u << 10)
#define RCC_CFGR_PPRE2_DIV2 (4u << 13)

#define RCC_AHB1ENR_GPIOA (1u << 0)
#define RCC_AHB1ENR_GPIOB (1u << 1)
#define RCC_AHB1ENR_GPIOC (1u << 2)
#define RCC_APB1ENR_TIM2 (1u << 0)
#define RCC_APB1ENR_TIM3 (1u << 1)
#define RCC_APB1ENR_TIM4 (1u << 2)
#define RCC_APB1ENR_TIM5 (1u << 3)
#define RCC_APB1ENR_TIM7 (1u << 5)
#define RCC_APB1ENR_TIM12 (1u << 6)
#define RCC_APB1ENR_TIM13 (1u << 7)
#define RCC_APB1ENR_TIM14 (1u << 8)
#define RCC_APB1ENR_USART2 (1u << 17)
#define RCC_APB1ENR_CAN1 (1u << 25)
#define RCC_APB2ENR_TIM1 (1u << 0)
#define RCC_APB2ENR_TIM8 (1u << 1)
#define RCC_APB2ENR_USART1 (1u << 4)
#define RCC_APB2ENR_TIM10 (1u << 17)
#define RCC_APB2ENR_TIM11 (1u << 18)

/* RCC_CSR reset flags: see watchdog_logic.h, which decodes them without touching hardware. */
#define RCC_CSR_RMVF (1u << 24)

/* ---- FLASH interface ---- */

typedef struct {
    volatile uint32_t ACR, KEYR, OPTKEYR, SR, CR, OPTCR;
} flash_regs_t;
#define FLASH ((flash_regs_t *)0x40023C00u)
#define FLASH_ACR_LATENCY_5WS (5u << 0)
#define FLASH_ACR_PRFTEN (1u << 8)
#define FLASH_ACR_ICEN (1u << 9)
#define FLASH_ACR_DCEN (1u << 10)
#define FLASH_KEY1 0x45670123u
#define FLASH_KEY2 0xCDEF89ABu
#define FLASH_SR_EOP (1u << 0)
#define FLASH_SR_OPERR (1u << 1)
#define FLASH_SR_WRPERR (1u << 4)
#define FLASH_SR_PGAERR (1u << 5)
#define FLASH_SR_PGPERR (1u << 6)
#define FLASH_SR_PGSERR (1u << 7)
#define FLASH_SR_BSY (1u << 16)
#define FLASH_SR_ERRORS \
    (FLASH_SR_OPERR | FLASH_SR_WRPERR | FLASH_SR_PGAERR | FLASH_SR_PGPERR | FLASH_SR_PGSERR)
#define FLASH_CR_PG (1u << 0)
#define FLASH_CR_SER (1u << 1)
#define FLASH_CR_SNB_SHIFT 3
#define FLASH_CR_SNB_MASK (0xFu << 3)
#define FLASH_CR_PSIZE_X32 (2u << 8)       /* 32-bit parallelism: needs VDD 2.7-3.6 V */
#define FLASH_CR_PSIZE_MASK (3u << 8)
#define FLASH_CR_STRT (1u << 16)
#define FLASH_CR_LOCK (1u << 31)

/* ---- GPIO ---- */

typedef struct {
    volatile uint32_t MODER, OTYPER, OSPEEDR, PUPDR, IDR, ODR, BSRR, LCKR, AFR[2];
} gpio_regs_t;
#define GPIOA ((gpio_regs_t *)0x40020000u)
#define GPIOB ((gpio_regs_t *)0x40020400u)
#define GPIOC ((gpio_regs_t *)0x40020800u)

/* ---- USART ---- */

typedef struct {
    volatile uint32_t SR, DR, BRR, CR1, CR2, CR3, GTPR;
} usart_regs_t;
#define USART1 ((usart_regs_t *)0x40011000u)
#define USART2 ((usart_regs_t *)0x40004400u)
#define USART_SR_PE (1u << 0)
#define USART_SR_FE (1u << 1)
#define USART_SR_NF (1u << 2)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)
#define USART1_IRQN 37
#define USART2_IRQN 38
#define CAN1_TX_IRQN 19
#define CAN1_RX0_IRQN 20
#define CAN1_SCE_IRQN 22
#define TIM7_IRQN 55

/* ---- General-purpose and advanced timers (one layout; absent registers read 0) ---- */

typedef struct {
    volatile uint32_t CR1, CR2, SMCR, DIER, SR, EGR, CCMR1, CCMR2, CCER, CNT, PSC, ARR, RCR;
    volatile uint32_t CCR[4];
    volatile uint32_t BDTR, DCR, DMAR;
} tim_regs_t;
#define TIM1 ((tim_regs_t *)0x40010000u)
#define TIM2 ((tim_regs_t *)0x40000000u)
#define TIM3 ((tim_regs_t *)0x40000400u)
#define TIM4 ((tim_regs_t *)0x40000800u)
#define TIM5 ((tim_regs_t *)0x40000C00u)
#define TIM7 ((tim_regs_t *)0x40001400u)
#define TIM8 ((tim_regs_t *)0x40010400u)
#define TIM10 ((tim_regs_t *)0x40014400u)
#define TIM11 ((tim_regs_t *)0x40014800u)
#define TIM12 ((tim_regs_t *)0x40001800u)
#define TIM13 ((tim_regs_t *)0x40001C00u)
#define TIM14 ((tim_regs_t *)0x40002000u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_URS (1u << 2)
#define TIM_CR1_OPM (1u << 3)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_SMCR_SMS_ENCODER_TI1_TI2 (3u << 0)   /* count on both edges of both inputs */
#define TIM_EGR_UG (1u << 0)
#define TIM_DIER_UIE (1u << 0)
#define TIM_BDTR_MOE (1u << 15)

/* ---- Independent watchdog ---- */

typedef struct {
    volatile uint32_t KR, PR, RLR, SR;
} iwdg_regs_t;
#define IWDG ((iwdg_regs_t *)0x40003000u)
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_START 0xCCCCu
#define IWDG_SR_PVU (1u << 0)
#define IWDG_SR_RVU (1u << 1)

/* ---- Device electronic signature ---- */

#define DEVICE_UID_ADDRESS 0x1FFF7A10u   /* 96-bit unique id, both parts */

static inline void dsb(void) { __asm volatile("dsb" ::: "memory"); }
static inline void isb(void) { __asm volatile("isb" ::: "memory"); }
static inline void compiler_barrier(void) { __asm volatile("" ::: "memory"); }
static inline void wait_for_interrupt(void) { __asm volatile("wfi"); }

#endif /* TDCR_STM32F4_REGS_H */
