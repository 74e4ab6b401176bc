/* SPDX-License-Identifier: MIT
 * The wncs 32-bit VM bare-metal on qemu's mps2-an385 (Makefile CROSS=cortex-m0plus): code, read-only
 * and initialised data in SSRAM1 at 0 (qemu loads the ELF there: nothing to copy), .bss (the static GC
 * heap) and the stack in SSRAM2/3 at 0x20000000. newlib's rdimon crt0 zeroes .bss and calls main(). */
MEMORY
{
  CODE (rwx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
ENTRY(Reset_Handler)
SECTIONS
{
  .text :
  {
    KEEP(*(.isr_vector))
    *(.text*)
    KEEP(*(.init))
    KEEP(*(.fini))
    *(.rodata*)
    . = ALIGN(4);
  } > CODE
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > CODE
  .preinit_array : { PROVIDE_HIDDEN(__preinit_array_start = .); KEEP(*(.preinit_array)) PROVIDE_HIDDEN(__preinit_array_end = .); } > CODE
  .init_array : { PROVIDE_HIDDEN(__init_array_start = .); KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array)) PROVIDE_HIDDEN(__init_array_end = .); } > CODE
  .fini_array : { PROVIDE_HIDDEN(__fini_array_start = .); KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array)) PROVIDE_HIDDEN(__fini_array_end = .); } > CODE
  .data : { . = ALIGN(4); *(.data*) . = ALIGN(4); } > CODE
  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    __bss_start__ = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM
  end = .;
  __end__ = .;
  PROVIDE(_end = .);
  __stack = ORIGIN(RAM) + LENGTH(RAM);
  __stack_top = __stack;
}
