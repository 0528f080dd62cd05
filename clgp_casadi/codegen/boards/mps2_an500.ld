/* mps2_an500.ld: memory of Arm's MPS2 Cortex-M7 (mps2-an500) board as qemu-system-arm models it.
 * FLASH: the 4 MB ZBT SSRAM1 at 0 that the board boots from (code and constants; the vector
 * table first); RAM: the 16 MB PSRAM at 0x60000000 (.data, .bss, then the heap growing up and the
 * stack growing down from its top). */
MEMORY
{
  FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM (rwx)  : ORIGIN = 0x60000000, LENGTH = 16M
}
ENTRY(Reset_Handler)
__stack_top__ = ORIGIN(RAM) + LENGTH(RAM);

SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text .text.*)
    *(.rodata .rodata.*)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
  __data_load__ = LOADADDR(.data);
  .data : {
    . = ALIGN(4);
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  .bss (NOLOAD) : {
    . = ALIGN(4);
    __bss_start__ = .;
    *(.bss .bss.*) *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM
  . = ALIGN(8);
  end = .;
  __end__ = .;
}
