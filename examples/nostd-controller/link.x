/* Memory layout of a typical Cortex-M4F part (STM32F4-class: 256 KiB flash at 0x0800_0000,
   64 KiB SRAM at 0x2000_0000). Adjust MEMORY for your chip; the rest is generic. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}

ENTRY(reset);

SECTIONS
{
  /* The vector table: the initial stack pointer, then the reset handler and the exception
     handlers (src/cortex_m.rs). The core reads it from the start of flash at power-up. */
  .vector_table ORIGIN(FLASH) :
  {
    LONG(ORIGIN(RAM) + LENGTH(RAM));
    KEEP(*(.vector_table.reset_vector));
    KEEP(*(.vector_table.exceptions));
  } > FLASH

  .text : ALIGN(4)
  {
    *(.text .text.*);
  } > FLASH

  .rodata : ALIGN(4)
  {
    *(.rodata .rodata.*);
    . = ALIGN(4);
  } > FLASH

  /* Initialised statics: stored in flash, copied to RAM by the reset handler. */
  .data : ALIGN(4)
  {
    __sdata = .;
    *(.data .data.*);
    . = ALIGN(4);
    __edata = .;
  } > RAM AT > FLASH
  __sidata = LOADADDR(.data);

  /* Zero-initialised statics: cleared by the reset handler. */
  .bss (NOLOAD) : ALIGN(4)
  {
    __sbss = .;
    *(.bss .bss.*);
    . = ALIGN(4);
    __ebss = .;
  } > RAM

  /* panic = "abort": no unwinding tables. */
  /DISCARD/ :
  {
    *(.ARM.exidx .ARM.exidx.* .ARM.extab.*);
  }
}
