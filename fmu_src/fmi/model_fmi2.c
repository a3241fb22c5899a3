/*
 * railgreen native runtime: the FMI 2.0 co-simulation functions of every native model, plain plumbing:
 * value references are checked against the generated variable table (rg_fmi2.c) and mapped onto the model
 * behind model.h (RailTrack: rail_model.c, RailContact: contact_model.c), which holds every rule. A refused
 * call returns fmi2Error, a value that is not
 * taken fmi2Warning; the reason is logged whether or not debug logging is on. Instances share the
 * expanded kernels (RG_KERNEL_FILES of the generated configuration; read-only after loading).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "rg_fmi2.h"

typedef struct {
    fmi2CallbackFunctions callbacks;
    char name[128];
    const rg_kernel *kernels[RG_KERNEL_COUNT];
    rg_model model;
} Instance;

/* ---- logging and verdicts ----------------------------------------------------------------------- */
/* Log a refusal as an error and give fmi2Error (c: the instance). */
#define refuse(c, ...) \
    (rg_log(&((Instance *)(c))->callbacks, ((Instance *)(c))->name, fmi2Error, __VA_ARGS__), fmi2Error)

/* The FMI status of a model verdict, its reason logged. */
static fmi2Status verdict(Instance *inst, rg_verdict v, const char *why)
{
    if (v == RG_DONE) {
        return fmi2OK;
    }
    fmi2Status status = v == RG_REFUSED ? fmi2Error : fmi2Warning;
    rg_log(&inst->callbacks, inst->name, status, "%s", why);
    return status;
}

static fmi2Status worse(fmi2Status a, fmi2Status b)
{
    return a > b ? a : b;
}

/* ---- FMI 2.0: common functions ------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)loggingOn; /* errors and warnings are always logged; there is nothing else to log */
    char why[RG_MESSAGE_SIZE];
    return rg_check_categories(nCategories, categories, why) == fmi2OK ? fmi2OK : refuse(c, "%s", why);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible, (void)loggingOn;
    const char *name = instanceName ? instanceName : RG_MODEL_NAME;
    static const char *const files[RG_KERNEL_COUNT] = RG_KERNEL_FILES, *const hashes[RG_KERNEL_COUNT] = RG_KERNEL_HASHES;
    char folder[4096], error[2 * 4200];
    const rg_kernel *kernels[RG_KERNEL_COUNT];
    if (fmuType != fmi2CoSimulation) {
        rg_log(functions, name, fmi2Error, "this FMU supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, RG_GUID) != 0) {
        rg_log(functions, name, fmi2Error, "GUID %s does not match this FMU's %s", fmuGUID ? fmuGUID : "(null)",
               RG_GUID);
        return NULL;
    }
    if (fmuResourceLocation == NULL || rg_resource_folder(fmuResourceLocation, folder, sizeof folder - 1) != 0) {
        rg_log(functions, name, fmi2Error, "resource location %s is not a file: URI",
               fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    strcat(folder, "/");
    if (rg_kernels_acquire(folder, RG_KERNEL_COUNT, files, hashes, RG_FAST, kernels, error, sizeof error) != 0) {
        rg_log(functions, name, fmi2Error, "%s", error);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL || rg_model_init(&inst->model, kernels) != 0) {
        rg_log(functions, name, fmi2Error, "not enough memory for an instance of %s", RG_MODEL_NAME);
        free(inst);
        rg_kernels_release(RG_KERNEL_COUNT, kernels);
        return NULL;
    }
    memcpy(inst->kernels, kernels, sizeof kernels);
    inst->callbacks = *functions;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) {
        return;
    }
    rg_model_free(&inst->model);
    rg_kernels_release(RG_KERNEL_COUNT, inst->kernels);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)c, (void)toleranceDefined, (void)tolerance, (void)startTime, (void)stopTimeDefined, (void)stopTime;
    return fmi2OK;
}

/* Calls that change nothing here: inputs may be set in any mode, outputs are always current. */
#define NOTHING_TO_DO(function)           \
    fmi2Status function(fmi2Component c) \
    {                                     \
        (void)c;                          \
        return fmi2OK;                    \
    }

NOTHING_TO_DO(fmi2EnterInitializationMode)
NOTHING_TO_DO(fmi2Terminate)

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char why[RG_WHY_SIZE];
    return verdict(c, rg_model_exit_initialization(&((Instance *)c)->model, why), why);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    rg_model_reset(&((Instance *)c)->model);
    return fmi2OK;
}

/* ---- variables ---------------------------------------------------------------------------------- */
static const rg_variable *variable(Instance *inst, fmi2ValueReference vr, rg_kind kind, int set)
{
    char why[RG_MESSAGE_SIZE];
    const rg_variable *var = rg_variable_of(RG_VARIABLES, RG_N_VARIABLES, vr, kind, set, why);
    if (var == NULL) {
        (void)refuse(inst, "%s", why);
    }
    return var;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_REAL, 0);
        if (var == NULL) {
            return fmi2Error;
        }
        value[i] = rg_model_get_real(&inst->model, var);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = c;
    fmi2Status status = fmi2OK;
    for (size_t i = 0; i < nvr && status != fmi2Error; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_REAL, 1);
        char why[RG_WHY_SIZE];
        status = var == NULL ? fmi2Error
                             : worse(status, verdict(inst, rg_model_set_real(&inst->model, var, value[i], why), why));
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_BOOLEAN, 0);
        if (var == NULL) {
            return fmi2Error;
        }
        value[i] = rg_model_get_flag(&inst->model, var) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = c;
    fmi2Status status = fmi2OK;
    for (size_t i = 0; i < nvr && status != fmi2Error; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_BOOLEAN, 1);
        char why[RG_WHY_SIZE];
        status = var == NULL ? fmi2Error : verdict(inst, rg_model_set_flag(&inst->model, var, value[i], why), why);
    }
    return status;
}

static fmi2Status no_such_variables(fmi2Component c, size_t nvr, const char *type)
{
    if (nvr == 0) {
        return fmi2OK;
    }
    return refuse(c, "this FMU has no %s variables", type);
}

/* Integer and String access: this FMU has no such variables (value references must not be used). */
#define NO_VARIABLES(function, type, qualifier, name)                                                    \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qualifier type value[]) \
    {                                                                                                     \
        (void)vr, (void)value;                                                                            \
        return no_such_variables(c, nvr, name);                                                           \
    }

NO_VARIABLES(fmi2GetInteger, fmi2Integer, , "Integer")
NO_VARIABLES(fmi2SetInteger, fmi2Integer, const, "Integer")
NO_VARIABLES(fmi2GetString, fmi2String, , "String")
NO_VARIABLES(fmi2SetString, fmi2String, const, "String")

/* ---- FMU state (the model keeps it) ------------------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    free(*state); /* a state passed back in is overwritten (FMI 2.0, 2.1.8) */
    *state = rg_model_snapshot(&((Instance *)c)->model);
    return *state ? fmi2OK : refuse(c, "%s", "not enough memory to save the FMU state");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    char why[RG_WHY_SIZE];
    return verdict(c, rg_model_resume(&((Instance *)c)->model, state, why), why);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)c;
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    char why[RG_WHY_SIZE];
    return verdict(c, rg_saved_size(state, size, why), why);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    char why[RG_WHY_SIZE];
    return verdict(c, rg_saved_serialize(state, (unsigned char *)bytes, size, why), why);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    char why[RG_WHY_SIZE];
    *state = rg_model_deserialize(&((Instance *)c)->model, (const unsigned char *)bytes, size, why);
    return *state ? fmi2OK : refuse(c, "%s", why);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return refuse(c, "%s", RG_NO_DIRECTIONAL);
}

/* ---- co-simulation ------------------------------------------------------------------------------ */
/* canInterpolateInputs: first derivatives of F, x, v at the current communication point, for the coming step
 * (the model applies its rules); element by element as fmi2SetReal. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *inst = c;
    fmi2Status status = fmi2OK;
    for (size_t i = 0; i < nvr && status != fmi2Error; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_REAL, 0);
        char why[RG_WHY_SIZE];
        status = var == NULL ? fmi2Error
                             : worse(status, verdict(inst, rg_model_set_derivative(&inst->model, var, order[i],
                                                                                    value[i], why), why));
    }
    return status;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, "%s", RG_NO_OUTPUT_DERIVATIVES);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = c;
    char why[RG_WHY_SIZE];
    return verdict(inst, rg_model_step(&inst->model, currentCommunicationPoint, communicationStepSize, why), why);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return refuse(c, "%s", RG_NO_CANCEL);
}

static fmi2Status no_status(fmi2Component c, fmi2StatusKind s)
{
    (void)s;
    return refuse(c, "%s", RG_NO_STATUS);
}

/* The five status getters of FMI 2.0, all refused the same way. */
#define STATUS_GETTER(function, type)                                                 \
    fmi2Status function(fmi2Component c, const fmi2StatusKind s, type *value)       \
    {                                                                                 \
        (void)value;                                                                  \
        return no_status(c, s);                                                       \
    }

STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetRealStatus, fmi2Real)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)
