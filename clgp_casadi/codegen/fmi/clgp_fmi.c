/* clgp_fmi.c: the fmi2 functions of a clgp_casadi co-simulation FMU; see clgp_fmi.h.
 *
 * Compiled against the FMI 2.0 headers (fmi2Functions.h, BSD-2-Clause, shipped with every
 * FMI importer and with FMPy). Capabilities: a fixed communication step (CLGP_DT), no FMU
 * state get/set, no directional derivatives, no asynchronous steps.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "clgp_fmi.h"
#include "clgp_learner_config.h"

#define MODE_INSTANTIATED 0
#define MODE_INITIALIZING 1
#define MODE_STEPPING 2
#define MODE_TERMINATED 3
#define MODE_ERROR 4

typedef struct {
  fmi2CallbackFunctions cb;
  char name[128];
  int logging, mode;
  long k;       /* communication steps taken */
  double t0;    /* fmi2SetupExperiment's start time */
  void *model;  /* clgp_fmi_model_size() bytes */
} instance;

static void log_message(instance *s, fmi2Status status, const char *category, const char *message) {
  if (s->cb.logger && (s->logging || status > fmi2Warning))
    s->cb.logger(s->cb.componentEnvironment, s->name, status, category, "%s", message);
}

static fmi2Status fail(instance *s, const char *message) {
  log_message(s, fmi2Error, "logStatusError", message);
  return fmi2Error;
}

static double t_of(const instance *s) { return s->t0 + (double)s->k * CLGP_DT; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  ((instance *)c)->logging = loggingOn ? 1 : 0;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  instance *s;
  if (!functions || fmuType != fmi2CoSimulation) return NULL;
  s = (instance *)calloc(1, sizeof(instance));
  if (!s) return NULL;
  s->cb = *functions;
  if (instanceName) strncpy(s->name, instanceName, sizeof(s->name) - 1);
  s->logging = loggingOn ? 1 : 0;
  s->model = calloc(1, clgp_fmi_model_size());
  if (!s->model) {
    free(s);
    return NULL;
  }
  clgp_fmi_model_defaults(s->model);
  return s;
}

void fmi2FreeInstance(fmi2Component c) {
  instance *s = (instance *)c;
  if (!s) return;
  free(s->model);
  free(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  instance *s = (instance *)c;
  if (s->mode != MODE_INSTANTIATED) return fail(s, "fmi2SetupExperiment: only after fmi2Instantiate");
  s->t0 = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  instance *s = (instance *)c;
  if (s->mode != MODE_INSTANTIATED) return fail(s, "fmi2EnterInitializationMode: only after fmi2Instantiate");
  s->mode = MODE_INITIALIZING;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  instance *s = (instance *)c;
  const char *message = 0;
  if (s->mode != MODE_INITIALIZING) return fail(s, "fmi2ExitInitializationMode: not in initialization mode");
  if (clgp_fmi_model_start(s->model, s->t0, &message) != CLGP_FMI_OK) {
    s->mode = MODE_ERROR;
    return fail(s, message ? message : "initialization failed");
  }
  s->k = 0;
  s->mode = MODE_STEPPING;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  ((instance *)c)->mode = MODE_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  instance *s = (instance *)c;
  memset(s->model, 0, clgp_fmi_model_size());
  clgp_fmi_model_defaults(s->model);
  s->k = 0;
  s->t0 = 0.0;
  s->mode = MODE_INSTANTIATED;
  return fmi2OK;
}

static int set_mode(const instance *s) {
  return s->mode == MODE_INSTANTIATED ? CLGP_FMI_INSTANTIATED
         : s->mode == MODE_INITIALIZING ? CLGP_FMI_INITIALIZING : CLGP_FMI_STEPPING;
}

static fmi2Status value_status(instance *s, int rc, const char *what) {
  if (rc == CLGP_FMI_OK) return fmi2OK;
  return fail(s, rc == CLGP_FMI_FIXED ? what : "no variable of this value reference and type");
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  instance *s = (instance *)c;
  size_t i;
  if (s->mode == MODE_ERROR) return fail(s, "fmi2GetReal: the instance is in error");
  for (i = 0; i < nvr; ++i) {
    fmi2Status st = value_status(s, clgp_fmi_get_real(s->model, s->k, t_of(s), vr[i], &value[i]), "");
    if (st != fmi2OK) return st;
  }
  return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  instance *s = (instance *)c;
  size_t i;
  for (i = 0; i < nvr; ++i) {
    fmi2Status st = value_status(s, clgp_fmi_get_integer(s->model, s->k, t_of(s), vr[i], &value[i]), "");
    if (st != fmi2OK) return st;
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  instance *s = (instance *)c;
  size_t i;
  if (s->mode == MODE_ERROR || s->mode == MODE_TERMINATED) return fail(s, "fmi2SetReal: not now");
  for (i = 0; i < nvr; ++i) {
    fmi2Status st = value_status(s, clgp_fmi_set_real(s->model, set_mode(s), vr[i], value[i]),
                                 "fmi2SetReal: a parameter is fixed after initialization, and an input "
                                 "cannot change once u was computed at this communication point");
    if (st != fmi2OK) return st;
  }
  return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  instance *s = (instance *)c;
  size_t i;
  if (s->mode == MODE_ERROR || s->mode == MODE_TERMINATED) return fail(s, "fmi2SetInteger: not now");
  for (i = 0; i < nvr; ++i) {
    fmi2Status st = value_status(s, clgp_fmi_set_integer(s->model, set_mode(s), vr[i], value[i]),
                                 "fmi2SetInteger: a parameter is fixed after initialization");
    if (st != fmi2OK) return st;
  }
  return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  return nvr ? fail((instance *)c, "fmi2GetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  return nvr ? fail((instance *)c, "fmi2SetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  return nvr ? fail((instance *)c, "fmi2GetString: this FMU has no String variables") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  return nvr ? fail((instance *)c, "fmi2SetString: this FMU has no String variables") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  instance *s = (instance *)c;
  const char *message = 0;
  int rc;
  if (s->mode != MODE_STEPPING) return fail(s, "fmi2DoStep: not after fmi2ExitInitializationMode");
  if (!(fabs(communicationStepSize - CLGP_DT) <= 1e-9 * CLGP_DT))
    return fail(s, "fmi2DoStep: the communication step must be the sample time dt of the generated controller");
  if (!(fabs(currentCommunicationPoint - t_of(s)) <= 0.5 * CLGP_DT))
    return fail(s, "fmi2DoStep: the communication point is not the next sample t_0 + k dt");
  rc = clgp_fmi_model_step(s->model, s->k, t_of(s), &message);
  if (rc == CLGP_FMI_ERROR) {
    s->mode = MODE_ERROR;
    return fail(s, message ? message : "the step failed");
  }
  s->k += 1;
  if (rc == CLGP_FMI_WARNING) {
    log_message(s, fmi2Warning, "logStatusWarning", message ? message : "");
    return fmi2Warning;
  }
  return fmi2OK;
}

/* Not supported (the capability flags of modelDescription.xml say so). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  return fail((instance *)c, "fmi2GetFMUstate: not supported");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  return fail((instance *)c, "fmi2SetFMUstate: not supported");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  return fail((instance *)c, "fmi2FreeFMUstate: not supported");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
  return fail((instance *)c, "fmi2SerializedFMUstateSize: not supported");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
  return fail((instance *)c, "fmi2SerializeFMUstate: not supported");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
  return fail((instance *)c, "fmi2DeSerializeFMUstate: not supported");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
  return fail((instance *)c, "fmi2GetDirectionalDerivative: not supported");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  return fail((instance *)c, "fmi2SetRealInputDerivatives: not supported (inputs are held over a step)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  return fail((instance *)c, "fmi2GetRealOutputDerivatives: not supported");
}
fmi2Status fmi2CancelStep(fmi2Component c) {
  return fail((instance *)c, "fmi2CancelStep: steps are synchronous");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
  return fail((instance *)c, "fmi2GetStatus: steps are synchronous");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
  instance *self = (instance *)c;
  if (s != fmi2LastSuccessfulTime) return fail(self, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
  *value = t_of(self);
  return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
  return fail((instance *)c, "fmi2GetIntegerStatus: steps are synchronous");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  return fail((instance *)c, "fmi2GetBooleanStatus: steps are synchronous");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
  return fail((instance *)c, "fmi2GetStringStatus: steps are synchronous");
}
