/* clgp_mcu_firmware.c: the controller and its learner alone, as firmware (`make mcu-size`).
 *
 * What a deployment links (no plant, no simulation): clgp_step runs in the SysTick interrupt
 * every CLGP_DT seconds on the measurements the drivers left in clgp_x_meas / clgp_a_meas and
 * leaves u in clgp_u_cmd; clgp_learn runs in the main loop. clgp_a_meas and clgp_u_cmd have
 * one entry per channel (CLGP_NU; a_i = y_i^(n_i) - [G(x) u_(k-1)]_i). Its flash and RAM are
 * what arm-none-eabi-size reports for this image. CLGP_CPU_HZ is the core clock (-DCLGP_CPU_HZ=). */
#include "clgp_learner.h"

#ifndef CLGP_CPU_HZ
#define CLGP_CPU_HZ 25000000UL /* the MPS2 boards' clock */
#endif

static clgp_controller ctl;
static const clgp_real w0[CLGP_NW] = CLGP_SIM_W0;
static const clgp_real x0[CLGP_NX] = CLGP_SIM_X0;

/* the drivers' side: filled by the sensor interrupts, read by the actuator's */
volatile clgp_real clgp_x_meas[CLGP_NX], clgp_a_meas[CLGP_NU], clgp_u_cmd[CLGP_NU];
volatile int clgp_status;
#if CLGP_RUNTIME_REFERENCE
volatile clgp_real clgp_r_ref[CLGP_NX + CLGP_NU]; /* [r_i, .., r_i^(n_i)] channel after channel */
#endif

void SysTick_Handler(void);

void SysTick_Handler(void) {
  clgp_real x[CLGP_NX], a[CLGP_NU], u[CLGP_NU];
  int i;
#if CLGP_RUNTIME_REFERENCE
  clgp_real r[CLGP_NX + CLGP_NU];
  for (i = 0; i < CLGP_NX + CLGP_NU; ++i) r[i] = clgp_r_ref[i];
#else
  clgp_real r = (clgp_real)ctl.k * CLGP_DT;
#endif
  for (i = 0; i < CLGP_NX; ++i) x[i] = clgp_x_meas[i];
  for (i = 0; i < CLGP_NU; ++i) {
    a[i] = clgp_a_meas[i];
    u[i] = 0.0;
  }
  clgp_status = clgp_step(&ctl, r, x, a, u);
  for (i = 0; i < CLGP_NU; ++i) clgp_u_cmd[i] = u[i];
}

int main(int argc, char **argv) {
  volatile unsigned long *syst = (volatile unsigned long *)0xE000E010UL; /* SysTick CSR, RVR, CVR */
  (void)argc;
  (void)argv;
  clgp_init(&ctl, w0, x0);
  syst[1] = (unsigned long)(CLGP_CPU_HZ * CLGP_DT) - 1UL;
  syst[2] = 0UL;
  syst[0] = 7UL; /* core clock, interrupt, enable */
  for (;;) clgp_learn(&ctl);
}
