/* clgp_fmi.h: the FMI 2.0 co-simulation interface of a generated clgp_casadi project.
 *
 * clgp_fmi.c implements every fmi2 function of a co-simulation FMU once; the model it wraps
 * (clgp_fmu_controller.c: clgp_step + clgp_learn; clgp_fmu_plant.c: the true plant, RK4)
 * supplies the hooks below. One communication step is the sample time CLGP_DT: the
 * communication point t_k = t_start + k dt is counted by the wrapper (k), so the model sees
 * the same t_k = k dt as clgp_sim.c. ISO C99; the model's state is one calloc per instance.
 */
#ifndef CLGP_FMI_H
#define CLGP_FMI_H

/* The hooks' results. */
#define CLGP_FMI_OK 0
#define CLGP_FMI_WARNING 1 /* the step went on; the message says what happened */
#define CLGP_FMI_ERROR 2
#define CLGP_FMI_UNKNOWN 3 /* no variable of that value reference and type */
#define CLGP_FMI_FIXED 4   /* the variable cannot be set now */

/* When a set_* hook is called (FMI's modes). */
#define CLGP_FMI_INSTANTIATED 0
#define CLGP_FMI_INITIALIZING 1
#define CLGP_FMI_STEPPING 2

unsigned long clgp_fmi_model_size(void);
/* The start values (fmi2Instantiate and fmi2Reset). */
void clgp_fmi_model_defaults(void *m);
/* Leaving initialization mode with the inputs and parameters set: t is t_0. */
int clgp_fmi_model_start(void *m, double t, const char **message);
int clgp_fmi_get_real(void *m, long k, double t, unsigned vr, double *value);
int clgp_fmi_set_real(void *m, int mode, unsigned vr, double value);
int clgp_fmi_get_integer(void *m, long k, double t, unsigned vr, int *value);
int clgp_fmi_set_integer(void *m, int mode, unsigned vr, int value);
/* One communication step from t_k = t_0 + k dt to t_k+1. */
int clgp_fmi_model_step(void *m, long k, double t, const char **message);

#endif /* CLGP_FMI_H */
