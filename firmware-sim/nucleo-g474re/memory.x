/* STM32G474RE in dual-bank mode (option bit DBANK = 1): src/layout.rs says why and what goes
   where; a host test checks that these numbers are the ones the flash adapter uses. */
MEMORY
{
  /* Flash bank 1: the program and its constants, nothing else, so that it runs on while bank 2 is
     erased or programmed (read-while-write). */
  FLASH  : ORIGIN = 0x08000000, LENGTH = 256K
  /* Flash bank 2: the model store (slot A image 32K, slot B image 32K, metadata A 2K, metadata B
     2K). Nothing is linked here; the rest of bank 2 is free. */
  MODELS : ORIGIN = 0x08040000, LENGTH = 68K
  /* SRAM1 80K + SRAM2 16K + CCM SRAM 32K (its data alias at 0x20018000), contiguous. */
  RAM    : ORIGIN = 0x20000000, LENGTH = 128K
}

/* The main stack (thread mode and the interrupts nested on it) grows down from the end of RAM
   towards .bss/.uninit: keep at least 16K for it (the m4-bench measures the control step's and the
   flash check's stack; README.md). */
_board_min_stack = 16K;
ASSERT(_stack_start - _stack_end >= _board_min_stack,
  "nucleo-g474re: less than 16K of RAM left for the stack: shrink the profile (src/profile.rs)")
