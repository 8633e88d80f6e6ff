/* The STM32F042K6 port: clock, the companion USART (DMA both ways), the half-duplex servo USART,
 * the EPM's 50 Hz PWM, the magnet record's flash page, the IWDG, and the main loop around the
 * portable core. It knows registers (f042.h, RM0091) and no protocol.
 *
 * Pins (LQFP32): PA2 USART2_TX / PA3 USART2_RX to the companion's 3.3 V UART (AF1); PA9
 * USART1_TX to the servo bus, single-wire half-duplex, open-drain with a pull-up to the bus's 5 V
 * (AF1; PA9 is 5 V tolerant); PA6 TIM3_CH1 to the EPM's signal input (AF1). */
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "config.h"
#include "f042.h"

#ifndef COMPANION_BAUD
#define COMPANION_BAUD 115200u
#endif
/* The servos' Baud Rate register (e-Manual: bit/s = 2,000,000 / (value + 1)); 16 is the
 * e-Manual's "115200" entry, in truth 117,647 bit/s, which the servo bus must run at */
#ifndef SERVO_BAUD_REGISTER
#define SERVO_BAUD_REGISTER 16u
#endif
#define SERVO_BUS_CLOCK_HZ 2000000u
#define SYSCLK_HZ 48000000u   /* from HSI48, or the PLL from HSI / 2 x 12 */
#define HSI_HZ 8000000u       /* the reset clock, when neither starts */
#define CLOCK_WAIT 20000u     /* polls of a ready flag (some ms at 8 MHz) before giving up */
#define RX_RING 256u
#define TX_RING 128u /* BOARD_TX_RING: the core skips a periodic STATUS that would not fit */

extern uint32_t _record_page;
#define RECORD_ADDR ((uint32_t)&_record_page)

static board_t board;
static uint32_t sysclk_hz = HSI_HZ; /* what clock_init got */
static uint8_t rx_ring[RX_RING];
static uint16_t rx_read;
static uint8_t tx_ring[TX_RING];
static uint16_t tx_head, tx_len, tx_dma_len; /* bytes queued from tx_head; of them in DMA */

/* ---------------------------------------------------------------- clock and time */

/* Whether (reg & mask) == want within CLOCK_WAIT polls: an oscillator that never starts must
 * not hang the board before its watchdog runs. */
static int settles(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    for (uint32_t i = 0; i < CLOCK_WAIT; i++) {
        if ((*reg & mask) == want) {
            return 1;
        }
    }
    return 0;
}

/* SYSCLK to `source` (RCC_CFGR SW), AHB and APB undivided; 1 when the switch took. */
static int switch_to(uint32_t source)
{
    RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_MASK) | source;
    return settles(&RCC_CFGR, RCC_CFGR_SWS_MASK, source << 2);
}

/* 48 MHz from the internal HSI48 (no crystal). Should it not start (RM0091 6.2.3: HSI48RDY), the
 * PLL makes 48 MHz from the 8 MHz HSI the chip resets on (6.2.4: HSI / 2 x 12); should that fail
 * too, the board runs on the HSI itself, every rate computed from the clock it got. */
static void clock_init(void)
{
    FLASH_ACR = FLASH_ACR_LATENCY_1WS | FLASH_ACR_PRFTBE; /* before the clock goes up */
    RCC_CR2 |= RCC_CR2_HSI48ON;
    if (settles(&RCC_CR2, RCC_CR2_HSI48RDY, RCC_CR2_HSI48RDY) && switch_to(RCC_CFGR_SW_HSI48)) {
        sysclk_hz = SYSCLK_HZ;
    } else {
        RCC_CR2 &= ~RCC_CR2_HSI48ON;
        RCC_CFGR = (RCC_CFGR & ~(RCC_CFGR_PLLSRC_MASK | RCC_CFGR_PLLMUL_MASK)) | RCC_CFGR_PLLMUL12;
        RCC_CR |= RCC_CR_PLLON;
        if (settles(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY) && switch_to(RCC_CFGR_SW_PLL)) {
            sysclk_hz = SYSCLK_HZ;
        } else {
            RCC_CR &= ~RCC_CR_PLLON;
            (void)switch_to(0); /* the HSI */
            FLASH_ACR = FLASH_ACR_PRFTBE; /* no wait state up to 24 MHz */
            sysclk_hz = HSI_HZ;
        }
    }
    RCC_AHBENR |= RCC_AHBENR_DMAEN | RCC_AHBENR_IOPAEN;
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_USART2EN;
    /* TIM2, 32 bits, counts microseconds and wraps after 71 minutes: the core's clock */
    TIM_PSC(TIM2_BASE) = sysclk_hz / 1000000u - 1u;
    TIM_ARR(TIM2_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM2_BASE) = TIM_EGR_UG;
    TIM_CR1(TIM2_BASE) = TIM_CR1_CEN;
}

static uint32_t now_us(void) { return TIM_CNT(TIM2_BASE); }

/* ---------------------------------------------------------------- pins */

static void pin_af(uint32_t pin, uint32_t af)
{
    GPIOA_MODER = (GPIOA_MODER & ~(3u << (2 * pin))) | (GPIO_MODE_AF << (2 * pin));
    GPIOA_OSPEEDR |= 3u << (2 * pin);
    if (pin < 8) {
        GPIOA_AFRL = (GPIOA_AFRL & ~(0xFu << (4 * pin))) | (af << (4 * pin));
    } else {
        GPIOA_AFRH = (GPIOA_AFRH & ~(0xFu << (4 * (pin - 8)))) | (af << (4 * (pin - 8)));
    }
}

/* ---------------------------------------------------------------- companion USART2 + DMA */

#define COMPANION USART2_BASE
#define SERVO USART1_BASE
#define DMA_TX 4u /* RM0091 table 29: USART2_TX on channel 4, USART2_RX on channel 5 */
#define DMA_RX 5u

static void companion_init(void)
{
    pin_af(2, 1);
    pin_af(3, 1);
    GPIOA_PUPDR |= 1u << (2 * 3); /* RX idles high with nothing plugged in */
    /* 16x oversampling (RM0091 27.5.4): BRR = fCK / baud, rounded; 115200: 417 (-0.08 %),
     * 1 Mbit/s: 48 (exact) */
    USART_BRR(COMPANION) = (sysclk_hz + COMPANION_BAUD / 2) / COMPANION_BAUD;
    USART_CR3(COMPANION) = USART_CR3_DMAR | USART_CR3_DMAT | USART_CR3_OVRDIS;
    DMA_CPAR(DMA_RX) = COMPANION + 0x24; /* RDR */
    DMA_CMAR(DMA_RX) = (uint32_t)rx_ring;
    DMA_CNDTR(DMA_RX) = RX_RING;
    DMA_CCR(DMA_RX) = DMA_CCR_MINC | DMA_CCR_CIRC | DMA_CCR_EN;
    DMA_CPAR(DMA_TX) = COMPANION + 0x28; /* TDR */
    USART_CR1(COMPANION) = USART_CR1_TE | USART_CR1_RE | USART_CR1_UE;
}

/* The bytes the RX DMA wrote since the last call (the ring: RX_RING bytes, a few ms at 1 Mbit/s
 * while a servo transaction blocks the loop). */
static size_t companion_read(uint8_t *out)
{
    uint16_t write = (uint16_t)(RX_RING - DMA_CNDTR(DMA_RX));
    size_t n = 0;
    while (rx_read != write) {
        out[n++] = rx_ring[rx_read];
        rx_read = (uint16_t)((rx_read + 1u) % RX_RING);
    }
    return n;
}

/* Retire what the TX DMA sent; start it on the next contiguous run of the ring. */
static void companion_send(void)
{
    if (tx_dma_len && DMA_CNDTR(DMA_TX) == 0) {
        tx_head = (uint16_t)((tx_head + tx_dma_len) % TX_RING);
        tx_len = (uint16_t)(tx_len - tx_dma_len);
        tx_dma_len = 0;
    }
    if (tx_dma_len == 0 && tx_len) {
        uint16_t run = (uint16_t)(tx_head + tx_len <= TX_RING ? tx_len : TX_RING - tx_head);
        DMA_CCR(DMA_TX) = 0;
        DMA_CMAR(DMA_TX) = (uint32_t)(tx_ring + tx_head);
        DMA_CNDTR(DMA_TX) = run;
        DMA_CCR(DMA_TX) = DMA_CCR_DIR | DMA_CCR_MINC | DMA_CCR_EN;
        tx_dma_len = run;
    }
}

static void companion_queue(void)
{
    static uint8_t out[TX_RING]; /* static: the stack is 1 KB */
    size_t n = board_take(&board, out, TX_RING - tx_len);
    for (size_t i = 0; i < n; i++) {
        tx_ring[(tx_head + tx_len + i) % TX_RING] = out[i];
    }
    tx_len = (uint16_t)(tx_len + n);
    companion_send();
}

/* ---------------------------------------------------------------- servo bus USART1 */

static void servo_init(void)
{
    pin_af(9, 1);
    GPIOA_OTYPER |= 1u << 9; /* open-drain (RM0091 27.5.14): released while the servos talk */
    /* the servos' own rate, 2 MHz / (register + 1): BRR = fCK x (register + 1) / 2 MHz, exact
     * at 48 MHz for every register value (16: 408); in kHz, so that 254 x 48 MHz fits 32 bits */
    const uint32_t khz = SERVO_BUS_CLOCK_HZ / 1000u;
    USART_BRR(SERVO) = (sysclk_hz / 1000u * (SERVO_BAUD_REGISTER + 1u) + khz / 2u) / khz;
    USART_CR3(SERVO) = USART_CR3_HDSEL | USART_CR3_OVRDIS;
    USART_CR1(SERVO) = USART_CR1_TE | USART_CR1_UE;
}

static uint16_t bus_transfer(void *ctx, const uint8_t *tx, uint16_t n, uint8_t *rx, uint16_t cap,
                             uint16_t expect, uint32_t timeout_us)
{
    (void)ctx;
    uint32_t u = SERVO;
    USART_CR1(u) = USART_CR1_TE | USART_CR1_UE; /* receiver off: no echo of our own bytes */
    for (uint16_t i = 0; i < n; i++) {
        while (!(USART_ISR(u) & USART_ISR_TXE)) {
        }
        USART_TDR(u) = tx[i];
    }
    while (!(USART_ISR(u) & USART_ISR_TC)) {
    }
    if (expect == 0) {
        return 0;
    }
    USART_ICR(u) = USART_ICR_ALL;
    (void)USART_RDR(u);
    USART_CR1(u) = USART_CR1_RE | USART_CR1_TE | USART_CR1_UE;
    uint16_t got = 0;
    uint32_t last = now_us();
    while (got < expect && got < cap && (uint32_t)(now_us() - last) < timeout_us) {
        if (USART_ISR(u) & USART_ISR_RXNE) {
            rx[got++] = (uint8_t)USART_RDR(u);
            last = now_us();
        }
    }
    USART_CR1(u) = USART_CR1_TE | USART_CR1_UE;
    return got;
}

/* ---------------------------------------------------------------- EPM PWM on TIM3_CH1 */

static void pwm_init(void)
{
    pin_af(6, 1);
    TIM_PSC(TIM3_BASE) = sysclk_hz / 1000000u - 1u; /* 1 us a count */
    TIM_ARR(TIM3_BASE) = 20000u - 1u;               /* 50 Hz */
    TIM_CCR1(TIM3_BASE) = 0;                        /* no pulse until the core says */
    TIM_CCMR1(TIM3_BASE) = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE;
    TIM_CCER(TIM3_BASE) = TIM_CCER_CC1E;
    TIM_EGR(TIM3_BASE) = TIM_EGR_UG;
    TIM_CR1(TIM3_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;
}

static void pwm_set_us(void *ctx, uint16_t us)
{
    (void)ctx;
    TIM_CCR1(TIM3_BASE) = us; /* preloaded: takes effect at the next period, no runt pulse */
}

/* ---------------------------------------------------------------- flash page */

static void flash_unlock(void)
{
    if (FLASH_CR & FLASH_CR_LOCK) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
}

static void flash_wait(void)
{
    while (FLASH_SR & FLASH_SR_BSY) {
    }
    FLASH_SR = FLASH_SR_EOP | FLASH_SR_PGERR | FLASH_SR_WRPRTERR; /* write 1 to clear */
}

static uint16_t flash_read16(void *ctx, uint16_t offset)
{
    (void)ctx;
    return REG16(RECORD_ADDR + offset);
}

static void flash_program16(void *ctx, uint16_t offset, uint16_t value)
{
    (void)ctx;
    flash_unlock();
    FLASH_CR |= FLASH_CR_PG;
    REG16(RECORD_ADDR + offset) = value;
    flash_wait();
    FLASH_CR &= ~FLASH_CR_PG;
    FLASH_CR |= FLASH_CR_LOCK;
}

static void flash_erase(void *ctx)
{
    (void)ctx;
    flash_unlock();
    FLASH_CR |= FLASH_CR_PER;
    FLASH_AR = RECORD_ADDR;
    FLASH_CR |= FLASH_CR_STRT;
    flash_wait();
    FLASH_CR &= ~FLASH_CR_PER;
    FLASH_CR |= FLASH_CR_LOCK;
}

/* ---------------------------------------------------------------- watchdog */

static void watchdog_init(void)
{
    IWDG_KR = IWDG_KEY_ENABLE;
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = 3;    /* LSI / 32: 1.25 kHz at the LSI's typical 40 kHz */
    IWDG_RLR = 625; /* 0.5 s (0.40 .. 0.67 s over the LSI's 30 .. 50 kHz) */
    while (IWDG_SR) {
    }
    IWDG_KR = IWDG_KEY_RELOAD;
}

/* ---------------------------------------------------------------- main loop */

int main(void)
{
    /* RCC_CSR: anything but a plain power-on (a supervisor's pin reset after a dip, the
     * watchdog, a software reset) is reported as BROWNOUT_RESET */
    int brownout = !(RCC_CSR & RCC_CSR_PORRSTF);
    RCC_CSR |= RCC_CSR_RMVF;
    clock_init();
    companion_init();
    servo_init();
    pwm_init();
    watchdog_init();
    static const port_t port = {
        .ctx = 0,
        .bus_transfer = bus_transfer,
        .pwm_set_us = pwm_set_us,
        .flash_read16 = flash_read16,
        .flash_program16 = flash_program16,
        .flash_erase = flash_erase,
    };
    board_init(&board, &board_thesis_config, &port, brownout);
    board_boot(&board, now_us());
    for (;;) {
        static uint8_t rx[RX_RING];
        size_t n = companion_read(rx);
        companion_send();
        board_step(&board, now_us(), rx, n, tx_len);
        companion_queue();
        if (board_watchdog_ok(&board, now_us())) {
            IWDG_KR = IWDG_KEY_RELOAD;
        }
    }
}
