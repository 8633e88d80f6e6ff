/* STM32F042K6 registers the port uses, from the reference manual RM0091 (STM32F0x1/F0x2/F0x8,
 * rev. 10): base addresses from section 2.2.2 "Memory map and register boundary addresses"
 * (table 1), offsets and bits from each peripheral's register map section named below. */
#ifndef F042_H
#define F042_H

#include <stdint.h>

#define REG(base, offset) (*(volatile uint32_t *)((base) + (offset)))
#define REG16(addr) (*(volatile uint16_t *)(addr))

/* Flash interface, RM0091 3.5 "Flash register description" */
#define FLASH_BASE 0x40022000u
#define FLASH_ACR REG(FLASH_BASE, 0x00)
#define FLASH_KEYR REG(FLASH_BASE, 0x04)
#define FLASH_SR REG(FLASH_BASE, 0x0C)
#define FLASH_CR REG(FLASH_BASE, 0x10)
#define FLASH_AR REG(FLASH_BASE, 0x14)
#define FLASH_ACR_LATENCY_1WS 0x1u /* 24 < SYSCLK <= 48 MHz */
#define FLASH_ACR_PRFTBE (1u << 4)
#define FLASH_KEY1 0x45670123u /* RM0091 3.2.2 "Unlocking the Flash memory" */
#define FLASH_KEY2 0xCDEF89ABu
#define FLASH_SR_BSY (1u << 0)
#define FLASH_SR_PGERR (1u << 2)
#define FLASH_SR_WRPRTERR (1u << 4)
#define FLASH_SR_EOP (1u << 5)
#define FLASH_CR_PG (1u << 0)
#define FLASH_CR_PER (1u << 1)
#define FLASH_CR_STRT (1u << 6)
#define FLASH_CR_LOCK (1u << 7)

/* Reset and clock control, RM0091 6.4 "RCC registers" */
#define RCC_BASE 0x40021000u
#define RCC_CR REG(RCC_BASE, 0x00)
#define RCC_CFGR REG(RCC_BASE, 0x04)
#define RCC_AHBENR REG(RCC_BASE, 0x14)
#define RCC_APB2ENR REG(RCC_BASE, 0x18)
#define RCC_APB1ENR REG(RCC_BASE, 0x1C)
#define RCC_CSR REG(RCC_BASE, 0x24)
#define RCC_CR2 REG(RCC_BASE, 0x34)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CFGR_SW_MASK 0x3u
#define RCC_CFGR_SW_PLL 0x2u
#define RCC_CFGR_SW_HSI48 0x3u /* SW[1:0] = 11 on STM32F04x/F07x/F09x */
#define RCC_CFGR_SWS_MASK (0x3u << 2)
#define RCC_CFGR_SWS_PLL (0x2u << 2)
#define RCC_CFGR_SWS_HSI48 (0x3u << 2)
#define RCC_CFGR_PLLSRC_MASK (0x3u << 15) /* PLLSRC[1:0] on F04x: 00 = HSI / 2 */
#define RCC_CFGR_PLLMUL_MASK (0xFu << 18)
#define RCC_CFGR_PLLMUL12 (0xAu << 18) /* PLLMUL = factor - 2 */
#define RCC_CR2_HSI48ON (1u << 16)
#define RCC_CR2_HSI48RDY (1u << 17)
#define RCC_AHBENR_DMAEN (1u << 0)
#define RCC_AHBENR_IOPAEN (1u << 17)
#define RCC_APB2ENR_USART1EN (1u << 14)
#define RCC_APB1ENR_TIM2EN (1u << 0)
#define RCC_APB1ENR_TIM3EN (1u << 1)
#define RCC_APB1ENR_USART2EN (1u << 17)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_PORRSTF (1u << 27)

/* GPIO, RM0091 8.4 "GPIO registers" */
#define GPIOA_BASE 0x48000000u
#define GPIOA_MODER REG(GPIOA_BASE, 0x00)
#define GPIOA_OTYPER REG(GPIOA_BASE, 0x04)
#define GPIOA_OSPEEDR REG(GPIOA_BASE, 0x08)
#define GPIOA_PUPDR REG(GPIOA_BASE, 0x0C)
#define GPIOA_AFRL REG(GPIOA_BASE, 0x20)
#define GPIOA_AFRH REG(GPIOA_BASE, 0x24)
#define GPIO_MODE_AF 0x2u

/* DMA, RM0091 10.4 "DMA registers"; channel x at 0x08 + 20 * (x - 1). Requests: table 29
 * (STM32F04x): channel 4 USART2_TX, channel 5 USART2_RX. */
#define DMA1_BASE 0x40020000u
#define DMA_CCR(ch) REG(DMA1_BASE, 0x08u + 20u * ((ch) - 1u))
#define DMA_CNDTR(ch) REG(DMA1_BASE, 0x0Cu + 20u * ((ch) - 1u))
#define DMA_CPAR(ch) REG(DMA1_BASE, 0x10u + 20u * ((ch) - 1u))
#define DMA_CMAR(ch) REG(DMA1_BASE, 0x14u + 20u * ((ch) - 1u))
#define DMA_CCR_EN (1u << 0)
#define DMA_CCR_DIR (1u << 4) /* 1: memory to peripheral */
#define DMA_CCR_CIRC (1u << 5)
#define DMA_CCR_MINC (1u << 7)

/* USART, RM0091 27.8 "USART registers" */
#define USART1_BASE 0x40013800u
#define USART2_BASE 0x40004400u
#define USART_CR1(u) REG(u, 0x00)
#define USART_CR2(u) REG(u, 0x04)
#define USART_CR3(u) REG(u, 0x08)
#define USART_BRR(u) REG(u, 0x0C)
#define USART_ISR(u) REG(u, 0x1C)
#define USART_ICR(u) REG(u, 0x20)
#define USART_RDR(u) REG(u, 0x24)
#define USART_TDR(u) REG(u, 0x28)
#define USART_CR1_UE (1u << 0)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR3_HDSEL (1u << 3) /* 27.5.14 single-wire half-duplex */
#define USART_CR3_DMAR (1u << 6)
#define USART_CR3_DMAT (1u << 7)
#define USART_CR3_OVRDIS (1u << 12)
#define USART_ISR_ORE (1u << 3)
#define USART_ISR_RXNE (1u << 5)
#define USART_ISR_TC (1u << 6)
#define USART_ISR_TXE (1u << 7)
#define USART_ICR_ALL 0x00121B5Fu /* every clear flag of USART_ICR */

/* General-purpose timers TIM2 (32-bit) and TIM3, RM0091 18.4 "TIMx registers" */
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM_CR1(t) REG(t, 0x00)
#define TIM_EGR(t) REG(t, 0x14)
#define TIM_CCMR1(t) REG(t, 0x18)
#define TIM_CCER(t) REG(t, 0x20)
#define TIM_CNT(t) REG(t, 0x24)
#define TIM_PSC(t) REG(t, 0x28)
#define TIM_ARR(t) REG(t, 0x2C)
#define TIM_CCR1(t) REG(t, 0x34)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_EGR_UG (1u << 0)
#define TIM_CCMR1_OC1PE (1u << 3)
#define TIM_CCMR1_OC1M_PWM1 (0x6u << 4)
#define TIM_CCER_CC1E (1u << 0)

/* Independent watchdog, RM0091 25.4 "IWDG registers"; clocked by the ~40 kHz LSI */
#define IWDG_BASE 0x40003000u
#define IWDG_KR REG(IWDG_BASE, 0x00)
#define IWDG_PR REG(IWDG_BASE, 0x04)
#define IWDG_RLR REG(IWDG_BASE, 0x08)
#define IWDG_SR REG(IWDG_BASE, 0x0C)
#define IWDG_KEY_ENABLE 0xCCCCu
#define IWDG_KEY_ACCESS 0x5555u
#define IWDG_KEY_RELOAD 0xAAAAu

#endif
