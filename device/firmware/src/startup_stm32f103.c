/* Vector table and reset handler of the STM32F103ZE (high-density: 60 interrupt lines,
 * RM0008 §10.1.2). The reset handler drives the outputs to the safe state before anything
 * else — before .data/.bss and before the clocks — then starts the C runtime and main(). */
#include <stdint.h>

#include "hal.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);

void Reset_Handler(void)
{
    hal_safe_outputs(); /* registers only: no RAM variable is ready yet */
    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;)
        *dst++ = *src++;
    for (uint32_t *dst = &_sbss; dst < &_ebss;)
        *dst++ = 0;
    main();
    for (;;) { /* main never returns; if it did, the watchdog resets the board */
    }
}

/* An unexpected interrupt or a fault: vent and stop kicking; the IWDG restarts the board,
 * which then reports FAULT WATCHDOG_RESET. Naked: the stack may be what failed (an overflow
 * into a bus fault, a corrupt SP), so nothing is pushed before MSP is reloaded from _estack
 * (the stack then holds nothing we need: the handler never returns); interrupts are masked
 * (PRIMASK) so no ISR runs on the dead program's state. hal_fault_stop() drives the safe
 * outputs with register writes only and starts the IWDG if it was not yet running. */
__attribute__((naked, noreturn)) void Default_Handler(void)
{
    __asm__ volatile("cpsid i\n"
                     "ldr r0, =_estack\n"
                     "msr msp, r0\n"
                     "b hal_fault_stop\n");
}

__attribute__((naked, noreturn)) void HardFault_Handler(void)
{
    __asm__ volatile("cpsid i\n"
                     "ldr r0, =_estack\n"
                     "msr msp, r0\n"
                     "b hal_fault_stop\n");
}

typedef void (*vector_t)(void);

#define N_VECTORS (16 + 60)

#define D Default_Handler
__attribute__((section(".isr_vector"), used)) static const vector_t vectors[N_VECTORS] = {
    (vector_t)(uintptr_t)&_estack, /* initial stack pointer */
    Reset_Handler,
    Default_Handler, /* NMI */
    HardFault_Handler,
    Default_Handler, /* MemManage */
    Default_Handler, /* BusFault */
    Default_Handler, /* UsageFault */
    0, 0, 0, 0, /* reserved */
    Default_Handler, /* SVCall */
    Default_Handler, /* DebugMon */
    0, /* reserved */
    Default_Handler, /* PendSV */
    SysTick_Handler,
    /* IRQ 0..59: every unused one vents (Default_Handler); USART1 is IRQ 37 */
    D, D, D, D, D, D, D, D,
    D, D, D, D, D, D, D, D,
    D, D, D, D, D, D, D, D,
    D, D, D, D, D, D, D, D,
    D, D, D, D, D,
    USART1_IRQHandler, /* IRQ 37 */
    D, D, D, D, D, D, D, D,
    D, D, D, D, D, D, D, D,
    D, D, D, D, D, D,
};
#undef D
