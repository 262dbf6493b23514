/* The STM32F103ZE hardware layer (wiring: docs/FIRMWARE.md). Registers through the
 * hand-written include/stm32f103.h.
 *
 * Valve output: DAC channel 1 on PA4 (12 bits, 0..3.3 V) into the x3.03 voltage amplifier
 * (0..10 V to the proportional valve). Chosen over TIM PWM + RC filter: a filter slow enough
 * to smooth PWM ripple to a few mV adds milliseconds of lag to a 5 ms loop, the DAC none.
 * The DAC's output buffer is OFF (BOFF1): buffered, the output only spans 0.2 V..VDDA-0.2 V,
 * so the safe "0 V" would leave the amplifier at ~0.6 V and 10 V would clip near 9.4 V.
 * Unbuffered it spans 0..VREF+ (mV from either rail) from a ~15 kOhm source, so the
 * amplifier must be non-inverting with a high-impedance (CMOS/JFET) input and its pull-down
 * >= 1 MOhm (docs/FIRMWARE.md, wiring): 1 MOhm against 15 kOhm costs < 1.5 % of gain, none at 0.
 *
 * Fail-safe wiring: solenoid and lift drivers are pulled down, and the solenoid valves are
 * normally open, so a floating pin (reset, a dead board) means "cylinder open to the valve,
 * lift stopped"; the valve amplifier's input is pulled down too, i.e. 0 V = retract. Switch
 * inputs read "stop" / "hatch closed" when a wire breaks. */
#include "hal.h"

#include "calib.h"
#include "stm32f103.h"

/* pins */
#define SOLENOID_PORT GPIOE_BASE /* PE0..PE3: high = energised = joint j's cylinder locked */
#define LIFT_PORT GPIOF_BASE     /* PF0 raise, PF1 lower (high = run); inputs PF2..PF4 */
#define PIN_LIFT_UP 0u
#define PIN_LIFT_DOWN 1u
#define PIN_END_UP 2u            /* NC switch to GND: reads high when the end is reached */
#define PIN_END_DOWN 3u
#define PIN_HATCH 4u             /* switch to GND closes when the hatch is OPEN */

/* ADC scan: sensors P1,1 P1,2 P2,1 P2,2 P3,1 P3,2 P4, supply, stroke pots of joints 1..4 */
#define N_ADC 12
static const uint8_t ADC_CHANNELS[N_ADC] = {0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13};
static volatile uint16_t adc_buf[N_ADC]; /* DMA1 channel 1, circular */

/* USART1 rings: single producer, single consumer (ISR and main loop) */
#define RX_SIZE 256u
#define TX_SIZE 1024u /* > 4 cycles of worst-case traffic (PROTOCOL.md §10) */
static volatile uint8_t rx_ring[RX_SIZE], tx_ring[TX_SIZE];
static volatile uint32_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint32_t rx_overflow; /* bytes lost to a full RX ring */
static uint32_t tx_dropped;           /* whole frames dropped at a full TX ring */

static volatile uint32_t ticks; /* SysTick, one per 5 ms cycle */
static uint32_t ticks_seen;
static uint32_t cyc_last, us_now, cyc_rem;
static bool by_watchdog;

static void pin_mode(uint32_t port, unsigned pin, uint32_t mode)
{
    volatile uint32_t *cr = pin < 8 ? &GPIO_CRL(port) : &GPIO_CRH(port);
    unsigned shift = (pin & 7u) * 4u;
    *cr = (*cr & ~(0xFu << shift)) | (mode << shift);
}

/* The safe state: valve 0 V (retract), every solenoid released (open), lift stopped. Only
 * register writes (it runs before .data/.bss exist), and valid on the reset clock (HSI). */
void hal_safe_outputs(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_IOPAEN | RCC_APB2ENR_IOPEEN | RCC_APB2ENR_IOPFEN;
    GPIO_BRR(SOLENOID_PORT) = 0x000Fu;
    GPIO_BRR(LIFT_PORT) = (1u << PIN_LIFT_UP) | (1u << PIN_LIFT_DOWN);
    for (unsigned j = 0; j < N_JOINTS; j++)
        pin_mode(SOLENOID_PORT, j, GPIO_MODE_OUT_PP);
    pin_mode(LIFT_PORT, PIN_LIFT_UP, GPIO_MODE_OUT_PP);
    pin_mode(LIFT_PORT, PIN_LIFT_DOWN, GPIO_MODE_OUT_PP);
    RCC_APB1ENR |= RCC_APB1ENR_DACEN;
    pin_mode(GPIOA_BASE, 4, GPIO_MODE_ANALOG);
    DAC_DHR12R1 = 0;
    DAC_CR |= DAC_CR_BOFF1 | DAC_CR_EN1; /* unbuffered: a true 0 V (see the top) */
}

/* A fault, a clock that does not start: the safe state, the watchdog started (it may not be
 * yet) and never kicked, so the board resets (and retries) within ~0.4 s at most. */
void hal_fault_stop(void)
{
    hal_safe_outputs();
    IWDG_KR = IWDG_KEY_START; /* no-op if running; else its reset default: /4, 4095: ~410 ms */
    for (;;) {
    }
}

/* A bounded wait for a clock flag: ~100 ms even on the 8 MHz reset clock (HSE starts in
 * ~2 ms, the PLL locks in ~0.2 ms). */
static bool wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    for (uint32_t n = 0; n < 200000u; n++)
        if ((*reg & mask) == want)
            return true;
    return false;
}

static void clocks_72mhz(void)
{
    /* No crystal (or no PLL lock): no fallback to the HSI, whose 1 % is too coarse for
     * 921 600 Bd and whose 64 MHz PLL limit would change every timing constant. Instead the
     * safe state with the watchdog started: the board resets and tries again, silent (no
     * IDENTIFY), so the host refuses it; outputs safe throughout (docs/FIRMWARE.md). */
    RCC_CR |= RCC_CR_HSEON;
    if (!wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY))
        hal_fault_stop();
    FLASH_ACR = FLASH_ACR_LATENCY_2 | FLASH_ACR_PRFTBE; /* before the clock goes up */
    RCC_CFGR = RCC_CFGR_PLLSRC_HSE | RCC_CFGR_PLLMUL9 | RCC_CFGR_PPRE1_DIV2 | RCC_CFGR_ADCPRE_DIV6;
    RCC_CR |= RCC_CR_PLLON;
    if (!wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY))
        hal_fault_stop();
    RCC_CFGR |= RCC_CFGR_SW_PLL;
    if (!wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL))
        hal_fault_stop();
}

static void gpio_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_IOPAEN | RCC_APB2ENR_IOPBEN | RCC_APB2ENR_IOPCEN;
    static const uint8_t pa_analog[] = {0, 1, 2, 3, 6, 7};
    for (unsigned k = 0; k < sizeof pa_analog; k++)
        pin_mode(GPIOA_BASE, pa_analog[k], GPIO_MODE_ANALOG);
    pin_mode(GPIOB_BASE, 0, GPIO_MODE_ANALOG);
    pin_mode(GPIOB_BASE, 1, GPIO_MODE_ANALOG);
    for (unsigned k = 0; k < 4; k++)
        pin_mode(GPIOC_BASE, k, GPIO_MODE_ANALOG);
    pin_mode(GPIOA_BASE, 9, GPIO_MODE_AF_PP);    /* USART1 TX */
    pin_mode(GPIOA_BASE, 10, GPIO_MODE_IN_PULL); /* USART1 RX, pulled up: an idle line */
    GPIO_BSRR(GPIOA_BASE) = 1u << 10;
    for (unsigned pin = PIN_END_UP; pin <= PIN_HATCH; pin++) {
        pin_mode(LIFT_PORT, pin, GPIO_MODE_IN_PULL);
        GPIO_BSRR(LIFT_PORT) = 1u << pin; /* pull-up */
    }
}

static void adc_init(void)
{
    RCC_AHBENR |= RCC_AHBENR_DMA1EN;
    RCC_APB2ENR |= RCC_APB2ENR_ADC1EN;
    DMA1_CPAR1 = ADC1_DR_ADDR;
    DMA1_CMAR1 = (uint32_t)(uintptr_t)adc_buf;
    DMA1_CNDTR1 = N_ADC;
    DMA1_CCR1 = DMA_CCR_CIRC | DMA_CCR_MINC | DMA_CCR_PSIZE_16 | DMA_CCR_MSIZE_16 |
                DMA_CCR_PL_HIGH | DMA_CCR_EN;
    uint32_t smpr1 = 0, smpr2 = 0, sq[3] = {0, 0, 0};
    for (unsigned k = 0; k < N_ADC; k++) {
        unsigned ch = ADC_CHANNELS[k];
        if (ch < 10)
            smpr2 |= ADC_SMP_239_5 << (3u * ch);
        else
            smpr1 |= ADC_SMP_239_5 << (3u * (ch - 10u));
        sq[k / 6u] |= (uint32_t)ch << (5u * (k % 6u)); /* SQR3: ranks 1-6, SQR2: 7-12 */
    }
    ADC1_SMPR1 = smpr1;
    ADC1_SMPR2 = smpr2;
    ADC1_SQR3 = sq[0];
    ADC1_SQR2 = sq[1];
    ADC1_SQR1 = (uint32_t)(N_ADC - 1) << 20; /* L: 12 conversions */
    ADC1_CR1 = ADC_CR1_SCAN;
    ADC1_CR2 = ADC_CR2_ADON;
    for (volatile int i = 0; i < 1000; i++) { /* tSTAB: >= 2 ADC clocks after power-up */
    }
    ADC1_CR2 |= ADC_CR2_RSTCAL;
    while (ADC1_CR2 & ADC_CR2_RSTCAL) {
    }
    ADC1_CR2 |= ADC_CR2_CAL;
    while (ADC1_CR2 & ADC_CR2_CAL) {
    }
    /* one 12-channel scan takes 12 x (239.5 + 12.5) / 12 MHz = 252 µs, continuously */
    ADC1_CR2 |= ADC_CR2_CONT | ADC_CR2_DMA | ADC_CR2_EXTSEL_SWSTART | ADC_CR2_EXTTRIG;
    ADC1_CR2 |= ADC_CR2_SWSTART;
}

static void usart_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    USART1_BRR = USART1_BRR_921600;
    USART1_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR_BYTE(IRQ_USART1) = 0x40; /* below SysTick (0), whose handler only counts: a byte
                                        * lasts 11 µs, far longer than that handler */
    NVIC_ISER(IRQ_USART1 / 32) = 1u << (IRQ_USART1 % 32);
}

void USART1_IRQHandler(void)
{
    uint32_t sr = USART1_SR;
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) { /* reading DR also clears ORE */
        uint8_t b = (uint8_t)USART1_DR;
        uint32_t next = (rx_head + 1u) % RX_SIZE;
        if (next == rx_tail) {
            rx_overflow++; /* the receiver's counters will see the hole as a bad frame */
        } else {
            rx_ring[rx_head] = b;
            rx_head = next;
        }
    }
    if ((USART1_CR1 & USART_CR1_TXEIE) && (sr & USART_SR_TXE)) {
        if (tx_tail == tx_head) {
            USART1_CR1 &= ~USART_CR1_TXEIE;
        } else {
            USART1_DR = tx_ring[tx_tail];
            tx_tail = (tx_tail + 1u) % TX_SIZE;
        }
    }
}

void SysTick_Handler(void) { ticks++; }

static void timers_init(void)
{
    DEMCR |= DEMCR_TRCENA; /* the cycle counter: the µs clock */
    DWT_CYCCNT = 0;
    DWT_CTRL |= DWT_CTRL_CYCCNTENA;
    SYST_RVR = SYSCLK_HZ / 200u - 1u; /* 5 ms */
    SYST_CVR = 0;
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
}

/* IWDG: LSI (30..60 kHz, nominally 40) / 8, reload 125: ~25 ms (17..33 ms) = 5 cycles. */
static void watchdog_init(void)
{
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = 1u; /* /8 */
    IWDG_RLR = 125u;
    IWDG_KR = IWDG_KEY_RELOAD;
    IWDG_KR = IWDG_KEY_START;
}

void hal_init(void)
{
    by_watchdog = (RCC_CSR & RCC_CSR_IWDGRSTF) != 0;
    RCC_CSR |= RCC_CSR_RMVF; /* clear the reset flags for the next boot */
    clocks_72mhz();
    gpio_init();
    adc_init();
    usart_init();
    timers_init();
    watchdog_init();
}

bool hal_reset_by_watchdog(void) { return by_watchdog; }

void hal_watchdog_kick(void) { IWDG_KR = IWDG_KEY_RELOAD; }

/* 72 cycles per µs; called every cycle, far more often than CYCCNT wraps (59.6 s) */
uint32_t hal_now_us(void)
{
    uint32_t c = DWT_CYCCNT;
    cyc_rem += c - cyc_last;
    cyc_last = c;
    us_now += cyc_rem / 72u;
    cyc_rem %= 72u;
    return us_now;
}

uint32_t hal_wait_cycle(void)
{
    /* Compare and sleep with interrupts masked (PRIMASK): a SysTick between the compare and
     * the wfi would otherwise sleep through to the next tick (a false OVERRUN). wfi wakes on a
     * pending interrupt even with PRIMASK set; cpsie lets it run, then look again. */
    __asm__ volatile("cpsid i" ::: "memory");
    while (ticks == ticks_seen) {
        __asm__ volatile("wfi");
        __asm__ volatile("cpsie i\n isb" ::: "memory"); /* SysTick / USART1 run here */
        __asm__ volatile("cpsid i" ::: "memory");
    }
    __asm__ volatile("cpsie i" ::: "memory");
    uint32_t t = ticks;
    uint32_t missed = t - ticks_seen - 1u;
    ticks_seen = t;
    return missed;
}

size_t hal_serial_read(uint8_t *buf, size_t max)
{
    size_t n = 0;
    while (n < max && rx_tail != rx_head) {
        buf[n++] = rx_ring[rx_tail];
        rx_tail = (rx_tail + 1u) % RX_SIZE;
    }
    return n;
}

void hal_serial_write(const uint8_t *buf, size_t n)
{
    /* the whole frame or nothing: half a frame on the wire would cost the host the next one
     * too. tx_tail only grows under us (the ISR drains), so the free space only grows. */
    uint32_t used = (tx_head + TX_SIZE - tx_tail) % TX_SIZE;
    if (n > TX_SIZE - 1u - used) {
        tx_dropped++; /* the link is not keeping up: app.c sets OVERRUN for it */
        return;
    }
    uint32_t h = tx_head;
    for (size_t i = 0; i < n; i++) {
        tx_ring[h] = buf[i];
        h = (h + 1u) % TX_SIZE;
    }
    tx_head = h; /* published once: the ISR never sees a partial frame */
    USART1_CR1 |= USART_CR1_TXEIE; /* the ISR drains the ring */
}

uint32_t hal_serial_lost(void) { return tx_dropped + rx_overflow; }

void hal_read_inputs(struct hal_inputs *in)
{
    for (int i = 0; i < N_SENSORS; i++)
        in->raw[i] = adc_buf[i];
    in->supply_raw = adc_buf[7];
    for (int j = 0; j < N_JOINTS; j++)
        in->stroke_raw[j] = adc_buf[8 + j];
    uint32_t idr = GPIO_IDR(LIFT_PORT);
    in->lift_up = (idr >> PIN_END_UP) & 1u;
    in->lift_down = (idr >> PIN_END_DOWN) & 1u;
    in->hatch_open = !((idr >> PIN_HATCH) & 1u);
}

void hal_set_outputs(const struct bl_outputs *out)
{
    uint32_t mv = out->valve_mv > 10000u ? 10000u : out->valve_mv;
    DAC_DHR12R1 = (mv * 4095u + 5000u) / 10000u;
    uint32_t lock = ~(uint32_t)out->solenoid_mask & 0x0Fu; /* mask bit set = open = released */
    GPIO_BSRR(SOLENOID_PORT) = lock | ((~lock & 0x0Fu) << 16);
    uint32_t up = out->lift > 0 ? 1u << PIN_LIFT_UP : 0u;
    uint32_t down = out->lift < 0 ? 1u << PIN_LIFT_DOWN : 0u;
    uint32_t set = up | down;
    uint32_t clear = ((1u << PIN_LIFT_UP) | (1u << PIN_LIFT_DOWN)) & ~set;
    GPIO_BSRR(LIFT_PORT) = set | (clear << 16);
}

void hal_board_id(uint8_t id[BOARD_ID_SIZE])
{
    const volatile uint8_t *uid = (const volatile uint8_t *)UID_BASE;
    for (int i = 0; i < BOARD_ID_SIZE; i++)
        id[i] = uid[i];
}
