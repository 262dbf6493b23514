/* STM32F103ZE registers, written by hand for just what the firmware uses (RM0008 rev 21 and
 * PM0056 for the Cortex-M3 core): no vendor headers, no download. Addresses and bit positions
 * cite the reference manual's register maps. */
#ifndef STM32F103_H
#define STM32F103_H

#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(addr))

/* --- RCC (RM0008 §7.3), base 0x4002 1000 --- */
#define RCC_BASE 0x40021000u
#define RCC_CR REG(RCC_BASE + 0x00)
#define RCC_CFGR REG(RCC_BASE + 0x04)
#define RCC_AHBENR REG(RCC_BASE + 0x14)
#define RCC_APB2ENR REG(RCC_BASE + 0x18)
#define RCC_APB1ENR REG(RCC_BASE + 0x1C)
#define RCC_CSR REG(RCC_BASE + 0x24)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CFGR_SW_PLL (2u << 0)
#define RCC_CFGR_SWS_MASK (3u << 2)
#define RCC_CFGR_SWS_PLL (2u << 2)
#define RCC_CFGR_PPRE1_DIV2 (4u << 8)   /* APB1 = 36 MHz (its maximum) */
#define RCC_CFGR_ADCPRE_DIV6 (2u << 14) /* ADC clock 12 MHz (maximum 14 MHz) */
#define RCC_CFGR_PLLSRC_HSE (1u << 16)
#define RCC_CFGR_PLLMUL9 (7u << 18)     /* 8 MHz crystal x 9 = 72 MHz */
#define RCC_AHBENR_DMA1EN (1u << 0)
#define RCC_APB2ENR_IOPAEN (1u << 2)
#define RCC_APB2ENR_IOPBEN (1u << 3)
#define RCC_APB2ENR_IOPCEN (1u << 4)
#define RCC_APB2ENR_IOPEEN (1u << 6)
#define RCC_APB2ENR_IOPFEN (1u << 7)
#define RCC_APB2ENR_ADC1EN (1u << 9)
#define RCC_APB2ENR_USART1EN (1u << 14)
#define RCC_APB1ENR_DACEN (1u << 29)
#define RCC_CSR_LSION (1u << 0)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_IWDGRSTF (1u << 29)

/* --- FLASH interface (§3.3.3) --- */
#define FLASH_ACR REG(0x40022000u)
#define FLASH_ACR_LATENCY_2 (2u << 0) /* 48 < SYSCLK <= 72 MHz */
#define FLASH_ACR_PRFTBE (1u << 4)

/* --- GPIO (§9.2): CRL/CRH hold 4 bits per pin: MODE[1:0] then CNF[1:0] --- */
#define GPIOA_BASE 0x40010800u
#define GPIOB_BASE 0x40010C00u
#define GPIOC_BASE 0x40011000u
#define GPIOE_BASE 0x40011800u
#define GPIOF_BASE 0x40011C00u
#define GPIO_CRL(base) REG((base) + 0x00)
#define GPIO_CRH(base) REG((base) + 0x04)
#define GPIO_IDR(base) REG((base) + 0x08)
#define GPIO_ODR(base) REG((base) + 0x0C)
#define GPIO_BSRR(base) REG((base) + 0x10)
#define GPIO_BRR(base) REG((base) + 0x14)
#define GPIO_MODE_ANALOG 0x0u    /* input, analog */
#define GPIO_MODE_IN_PULL 0x8u   /* input with pull-up (ODR bit 1) or pull-down (0) */
#define GPIO_MODE_OUT_PP 0x2u    /* general-purpose push-pull output, 2 MHz */
#define GPIO_MODE_AF_PP 0xBu     /* alternate-function push-pull, 50 MHz */
#define GPIO_MODE_IN_FLOAT 0x4u  /* the reset state */

/* --- USART1 (§27.6), on APB2 = 72 MHz --- */
#define USART1_BASE 0x40013800u
#define USART1_SR REG(USART1_BASE + 0x00)
#define USART1_DR REG(USART1_BASE + 0x04)
#define USART1_BRR REG(USART1_BASE + 0x08)
#define USART1_CR1 REG(USART1_BASE + 0x0C)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)
#define USART1_BRR_921600 0x004Eu /* 72 MHz / (16 x 4.875) = 923 077 Bd (PROTOCOL.md §1) */

/* --- ADC1 (§11.12) --- */
#define ADC1_BASE 0x40012400u
#define ADC1_SR REG(ADC1_BASE + 0x00)
#define ADC1_CR1 REG(ADC1_BASE + 0x04)
#define ADC1_CR2 REG(ADC1_BASE + 0x08)
#define ADC1_SMPR1 REG(ADC1_BASE + 0x0C)
#define ADC1_SMPR2 REG(ADC1_BASE + 0x10)
#define ADC1_SQR1 REG(ADC1_BASE + 0x2C)
#define ADC1_SQR2 REG(ADC1_BASE + 0x30)
#define ADC1_SQR3 REG(ADC1_BASE + 0x34)
#define ADC1_DR_ADDR (ADC1_BASE + 0x4C)
#define ADC_CR1_SCAN (1u << 8)
#define ADC_CR2_ADON (1u << 0)
#define ADC_CR2_CONT (1u << 1)
#define ADC_CR2_CAL (1u << 2)
#define ADC_CR2_RSTCAL (1u << 3)
#define ADC_CR2_DMA (1u << 8)
#define ADC_CR2_EXTSEL_SWSTART (7u << 17)
#define ADC_CR2_EXTTRIG (1u << 20)
#define ADC_CR2_SWSTART (1u << 22)
#define ADC_SMP_239_5 7u /* 239.5 cycles: high-impedance sensor dividers settle */

/* --- DMA1 channel 1 (§13.4): ADC1's request --- */
#define DMA1_BASE 0x40020000u
#define DMA1_CCR1 REG(DMA1_BASE + 0x08)
#define DMA1_CNDTR1 REG(DMA1_BASE + 0x0C)
#define DMA1_CPAR1 REG(DMA1_BASE + 0x10)
#define DMA1_CMAR1 REG(DMA1_BASE + 0x14)
#define DMA_CCR_EN (1u << 0)
#define DMA_CCR_CIRC (1u << 5)
#define DMA_CCR_MINC (1u << 7)
#define DMA_CCR_PSIZE_16 (1u << 8)
#define DMA_CCR_MSIZE_16 (1u << 10)
#define DMA_CCR_PL_HIGH (2u << 12)

/* --- DAC (§12.5), channel 1 on PA4 --- */
#define DAC_BASE 0x40007400u
#define DAC_CR REG(DAC_BASE + 0x00)
#define DAC_DHR12R1 REG(DAC_BASE + 0x08)
#define DAC_CR_EN1 (1u << 0)
#define DAC_CR_BOFF1 (1u << 1) /* output buffer off: rail to rail, ~15 kOhm source */

/* --- IWDG (§19.4), clocked by the ~40 kHz LSI --- */
#define IWDG_BASE 0x40003000u
#define IWDG_KR REG(IWDG_BASE + 0x00)
#define IWDG_PR REG(IWDG_BASE + 0x04)
#define IWDG_RLR REG(IWDG_BASE + 0x08)
#define IWDG_SR REG(IWDG_BASE + 0x0C)
#define IWDG_KEY_ACCESS 0x5555u
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_START 0xCCCCu

/* --- Cortex-M3 core (PM0056) --- */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2) /* the processor clock */
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))
#define SCB_AIRCR REG(0xE000ED0Cu)
#define DEMCR REG(0xE000EDFCu)
#define DEMCR_TRCENA (1u << 24)
#define DWT_CTRL REG(0xE0001000u)
#define DWT_CYCCNT REG(0xE0001004u)
#define DWT_CTRL_CYCCNTENA (1u << 0)

#define IRQ_USART1 37

/* 96-bit unique device id (§30.2) */
#define UID_BASE 0x1FFFF7E8u

#define SYSCLK_HZ 72000000u

#endif
