/* STM32F042K6: 32 KB flash at 0x08000000 (32 pages of 1 KB, RM0091 3.2.1 table 3), 6 KB SRAM at
 * 0x20000000. The last flash page holds the magnet record (firmware/core/record.h); the code may
 * not grow into it. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 31K
    RECORD (r)  : ORIGIN = 0x08007C00, LENGTH = 1K
    RAM (rwx)   : ORIGIN = 0x20000000, LENGTH = 6K
}

_record_page = ORIGIN(RECORD);
_stack_size = 1024;

ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    /* board_next_deadline and board_info are called by no code of the port: kept (about 100
     * bytes) for the emulator that executes this binary (mcu_emulator/stm32/), which asks
     * them when the main loop next has work and what the board counts and believes */
    .text : {
        KEEP(*(.text.board_next_deadline)) KEEP(*(.text.board_info))
        *(.text*) *(.rodata*) . = ALIGN(4);
    } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    /* the stack is the top 1 KB of RAM, where the reset's stack pointer starts: the link fails
     * when .data and .bss reach into it (the Cortex-M0 has no MPU to guard it at run time) */
    .stack ORIGIN(RAM) + LENGTH(RAM) - _stack_size (NOLOAD) : {
        _sstack = .;
        . = . + _stack_size;
        _estack = .;
    } > RAM
    ASSERT(_ebss <= _sstack, "RAM: .data and .bss reach into the stack")
    /DISCARD/ : { *(.ARM.exidx*) *(.comment) }
}
