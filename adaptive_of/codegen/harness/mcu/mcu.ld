/* Linker script of the replay image on the QEMU MPS2 boards (AN386 Cortex-M4, AN500
 * Cortex-M7): code and constants in the SSRAM at 0 that the boards boot from, data, bss,
 * heap (newlib's stdio buffers only) and the stack in the RAM at 0x20000000. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 1M
}

STACK_SIZE = 16K;

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))   /* the core reads the vector table at address 0 */
    *(.text*)
    KEEP(*(.init))
    KEEP(*(.fini))
    *(.rodata*)
    . = ALIGN(4);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .preinit_array : { KEEP(*(.preinit_array*)) } > FLASH
  .init_array : { KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array*)) } > FLASH
  .fini_array : { KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array*)) } > FLASH

  .data :
  {
    . = ALIGN(4);
    __data_start = .;
    *(.data*)
    . = ALIGN(4);
    __data_end = .;
  } > RAM AT > FLASH
  __data_load = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    __bss_start = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end = .;
  } > RAM

  . = ALIGN(8);
  end = .;              /* newlib's _sbrk starts the heap here */
  __end__ = .;

  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
  __stack_bottom = __stack_top - STACK_SIZE;
  ASSERT(end <= __stack_bottom, "heap and stack overlap: RAM too small")
}
