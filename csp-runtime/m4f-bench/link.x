/* Memory map of QEMU's `mps2-an386` (Arm MPS2 FPGA image AN386: a Cortex-M4 with FPU), from
   QEMU's hw/arm/mps2.c: 4 MiB ZBT SSRAM1 at 0x0000_0000 (the code memory: the core reads the
   vector table from address 0 at reset) and 4 MiB ZBT SSRAM2/3 at 0x2000_0000 (data). Both are
   plain RAM in QEMU; `-kernel image.elf` writes every loadable section at its load address. */
MEMORY
{
  CODE : ORIGIN = 0x00000000, LENGTH = 4M
  RAM  : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(reset);

SECTIONS
{
  /* The vector table: the initial stack pointer (top of RAM), the reset handler, then the
     exception handlers (src/startup.rs). */
  .vector_table ORIGIN(CODE) :
  {
    LONG(ORIGIN(RAM) + LENGTH(RAM));
    KEEP(*(.vector_table.reset_vector));
    KEEP(*(.vector_table.exceptions));
  } > CODE

  .text : ALIGN(4)
  {
    *(.text .text.*);
  } > CODE

  .rodata : ALIGN(4)
  {
    *(.rodata .rodata.*);
    . = ALIGN(4);
  } > CODE

  /* Initialised statics: loaded into CODE, copied to RAM by the reset handler (as on a chip
     with flash, although in QEMU both are RAM). */
  .data : ALIGN(4)
  {
    __sdata = .;
    *(.data .data.*);
    . = ALIGN(4);
    __edata = .;
  } > RAM AT > CODE
  __sidata = LOADADDR(.data);

  /* Zero-initialised statics (the allocator's arena among them): cleared by the reset
     handler. */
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
