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
_estack = ORIGIN(RAM) + LENGTH(RAM);

ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    .stack (NOLOAD) : { . = ALIGN(8); . = . + _stack_size; } > RAM
    /DISCARD/ : { *(.ARM.exidx*) *(.comment) }
}
