/* startup_cortex_m.c: reset handler and vector table of the clgp_casadi microcontroller targets
 * (Cortex-M4F and Cortex-M7 on Arm's MPS2 boards, as emulated by qemu-system-arm).
 *
 * On reset the core loads the stack pointer and Reset_Handler from the table below (placed at
 * address 0 by the board's linker script); Reset_Handler copies .data from flash to RAM, zeroes
 * .bss, grants the FPU (the code is built with -mfloat-abi=hard), opens the semihosting
 * stdin/stdout/stderr (newlib's rdimon) and calls main; main's value is the exit status that
 * semihosting hands to qemu. A fault ends the program with status 70 instead of hanging. */
#include <stdlib.h>

extern unsigned long __data_load__, __data_start__, __data_end__, __bss_start__, __bss_end__;
extern void __stack_top__(void); /* a linker symbol: the initial stack pointer */
extern int main(int argc, char **argv);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Fault_Handler(void);
void SysTick_Handler(void) __attribute__((weak, alias("Fault_Handler"))); /* the firmware's control interrupt */

void Fault_Handler(void) { _Exit(70); }

/* The Cortex-M system exceptions: initial SP, reset, NMI, HardFault, MemManage, BusFault,
 * UsageFault, 4 reserved, SVCall, DebugMonitor, reserved, PendSV, SysTick. */
__attribute__((section(".vectors"), used)) void (*const clgp_vectors[16])(void) = {
    __stack_top__, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, SysTick_Handler};

void Reset_Handler(void) {
  static char name[] = "clgp", *argv[] = {name, 0};
  unsigned long *src = &__data_load__, *dst = &__data_start__;
  while (dst < &__data_end__) *dst++ = *src++;
  for (dst = &__bss_start__; dst < &__bss_end__;) *dst++ = 0;
  *(volatile unsigned long *)0xE000ED88UL |= 0xFUL << 20; /* CPACR: CP10, CP11 full access */
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  initialise_monitor_handles();
  exit(main(1, argv));
}
