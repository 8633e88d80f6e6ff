/* Cortex-M0 start-up for the STM32F042: the vector table (core exceptions, ARMv6-M; the 32
 * peripheral interrupts of RM0091 table 37 all go to the default handler: the firmware polls and
 * uses DMA, no interrupt is enabled), .data copied from flash, .bss cleared, then main. */
#include <stdint.h>
#include <string.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);

void Reset_Handler(void);

static void Default_Handler(void)
{
    for (;;) {
        /* an unexpected fault: stop kicking the watchdog, which resets the board */
    }
}

typedef void (*handler_t)(void);

typedef struct {
    uint32_t *stack;
    handler_t core[15]; /* reset, NMI, HardFault, 7 reserved, SVCall, 2 reserved, PendSV, SysTick */
    handler_t irq[32];
} vectors_t;

#define D Default_Handler
#define D8 D, D, D, D, D, D, D, D

__attribute__((section(".isr_vector"), used)) static const vectors_t vectors = {
    &_estack,
    {Reset_Handler, D, D, 0, 0, 0, 0, 0, 0, 0, D, 0, 0, D, D},
    {D8, D8, D8, D8},
};

void Reset_Handler(void)
{
    memcpy(&_sdata, &_sidata, (size_t)((uintptr_t)&_edata - (uintptr_t)&_sdata));
    memset(&_sbss, 0, (size_t)((uintptr_t)&_ebss - (uintptr_t)&_sbss));
    (void)main();
    for (;;) {
    }
}
