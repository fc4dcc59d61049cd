/* Memory map of QEMU's mps2-an386 (ARM MPS2 FPGA board, AN386 image: Cortex-M4 with FPU).
 * QEMU hw/arm/mps2.c, and the AN386 application note:
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1, 4 MiB: code (the vector table is read at 0x0)
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3, 4 MiB: data
 * On a real Cortex-M4F part use its own map (e.g. STM32F407: FLASH 1M at 0x08000000, RAM 128K
 * at 0x20000000); the footprint run-qemu measures is what has to fit. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  /* The board has 4 MiB here; the firmware uses the first 128 KiB (an STM32F407's main SRAM),
   * which bounds the stack region that is painted and scanned for the high-water mark. */
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}

/* The recorded state samples are test data, not part of the controller: keep them out of
 * .rodata so that `.text + .rodata` is the controller program's own flash footprint. */
SECTIONS
{
  .rbfst_samples : ALIGN(4)
  {
    KEEP(*(.rbfst_samples .rbfst_samples.*));
    . = ALIGN(4);
  } > FLASH
} INSERT AFTER .rodata;
