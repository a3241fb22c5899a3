/*
 * railgreen native runtime: the FMI 3.0 co-simulation functions of every native model, plumbing over the same
 * model as the FMI 2.0 layer (model_fmi2.c), the one behind model.h (RailTrack: rail_model.c, RailContact:
 * contact_model.c), which holds every rule. The FMI 3.0 variables are groups of the FMI 2.0 rows (RG3_VARIABLES,
 * generated from the same list as both model descriptions): a model's per-contact, per-observer and per-sleeper
 * variables are arrays whose size is a structural parameter (n_contacts, n_observers, n_sleepers), compiled in; the
 * kernels are those of RG_KERNEL_FILES, shared by the instances of the process. Refused calls return fmi3Error, a
 * value not taken fmi3Warning, with the reason logged. The inputs are extrapolated over a step by the model's rule;
 * FMI 3.0 has no input derivatives (fmi2SetRealInputDerivatives was replaced by the intermediate update mode, which
 * these FMUs do not provide: providesIntermediateUpdate="false"), so no derivative is ever given here.
 */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    const rg_kernel *kernels[RG_KERNEL_COUNT];
    rg_model model;
} Instance;

static void log_status(Instance *inst, fmi3Status status, const char *message)
{
    static const char *categories[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                       "logStatusFatal"};
    if (inst != NULL && inst->log != NULL) {
        inst->log(inst->environment, status, categories[status], message);
    }
}

static fmi3Status refuse(Instance *inst, const char *why)
{
    log_status(inst, fmi3Error, why);
    return fmi3Error;
}

static fmi3Status verdict(Instance *inst, rg_verdict v, const char *why)
{
    if (v == RG_DONE) {
        return fmi3OK;
    }
    fmi3Status status = v == RG_REFUSED ? fmi3Error : fmi3Warning;
    log_status(inst, status, why);
    return status;
}

/* ---- instances ---------------------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)loggingOn; /* errors and warnings are always logged; there is nothing else to log */
    char why[RG_MESSAGE_SIZE];
    return rg_check_categories(nCategories, categories, why) == fmi2OK ? fmi3OK : refuse(instance, why);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instanceName, (void)visible, (void)loggingOn, (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables, (void)nRequiredIntermediateVariables, (void)intermediateUpdate;
    Instance reporter = {instanceEnvironment, logMessage, {0}, {0}};
    static const char *const files[RG_KERNEL_COUNT] = RG_KERNEL_FILES, *const hashes[RG_KERNEL_COUNT] = RG_KERNEL_HASHES;
    char folder[4096], error[2 * 4200];
    const rg_kernel *kernels[RG_KERNEL_COUNT];
    if (eventModeUsed) {
        refuse(&reporter, "this FMU has no event mode (hasEventMode=false)");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, RG_GUID) != 0) {
        refuse(&reporter, "the instantiation token does not match this FMU's");
        return NULL;
    }
    if (resourcePath == NULL || strlen(resourcePath) + 2 > sizeof folder) {
        refuse(&reporter, "no resource path");
        return NULL;
    }
    size_t length = strlen(resourcePath);
    int separator = length > 0 && (resourcePath[length - 1] == '/' || resourcePath[length - 1] == '\\');
    snprintf(folder, sizeof folder, "%s%s", resourcePath, separator ? "" : "/");
    if (rg_kernels_acquire(folder, RG_KERNEL_COUNT, files, hashes, RG_FAST, kernels, error, sizeof error) != 0) {
        refuse(&reporter, error);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL || rg_model_init(&inst->model, kernels) != 0) {
        refuse(&reporter, "not enough memory for an instance of " RG_MODEL_NAME);
        free(inst);
        rg_kernels_release(RG_KERNEL_COUNT, kernels);
        return NULL;
    }
    memcpy(inst->kernels, kernels, sizeof kernels);
    inst->environment = instanceEnvironment;
    inst->log = logMessage;
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    Instance reporter = {instanceEnvironment, logMessage, {0}, {0}};
    refuse(&reporter, "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    return fmi3InstantiateModelExchange(instanceName, instantiationToken, resourcePath, visible, loggingOn,
                                        instanceEnvironment, logMessage);
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *inst = instance;
    if (inst != NULL) {
        rg_model_free(&inst->model);
        rg_kernels_release(RG_KERNEL_COUNT, inst->kernels);
        free(inst);
    }
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)instance, (void)toleranceDefined, (void)tolerance, (void)startTime, (void)stopTimeDefined, (void)stopTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    char why[RG_WHY_SIZE];
    return verdict(instance, rg_model_exit_initialization(&((Instance *)instance)->model, why), why);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    rg_model_reset(&((Instance *)instance)->model);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = instance;
    char why[RG_WHY_SIZE];
    fmi3Status status = verdict(inst, rg_model_step(&inst->model, currentCommunicationPoint, communicationStepSize, why),
                                why);
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = false;
    *lastSuccessfulTime = status == fmi3OK ? currentCommunicationPoint + communicationStepSize : currentCommunicationPoint;
    return status;
}

/* ---- variables: groups of the FMI 2.0 rows ------------------------------------------------------ */
static const rg3_variable *group(Instance *inst, fmi3ValueReference vr, rg3_kind kind, int set)
{
    char why[RG_MESSAGE_SIZE];
    if (vr >= RG3_N_VARIABLES || RG3_VARIABLES[vr].kind != kind) {
        snprintf(why, sizeof why, "value reference %u is not a %s variable of this FMU", vr, RG3_KIND_NAMES[kind]);
        refuse(inst, why);
        return NULL;
    }
    if (set && RG3_VARIABLES[vr].causality == RG_OUTPUT) {
        snprintf(why, sizeof why, "%s is an output and cannot be set", RG3_VARIABLES[vr].name);
        refuse(inst, why);
        return NULL;
    }
    return &RG3_VARIABLES[vr];
}

/* Refuse a call whose nValues is not its value references' element count (used). */
static fmi3Status too_few(Instance *inst, size_t used, size_t nValues)
{
    char why[RG_MESSAGE_SIZE];
    snprintf(why, sizeof why, "%zu values given, the value references have %zu", nValues, used);
    return refuse(inst, why);
}

/* The elements of the value references (an unknown one counts 1: group() refuses it). */
static size_t elements(const fmi3ValueReference vr[], size_t nvr)
{
    size_t count = 0;
    for (size_t i = 0; i < nvr; i++) {
        count += vr[i] < RG3_N_VARIABLES ? (size_t)RG3_VARIABLES[vr[i]].count : 1;
    }
    return count;
}

/* The values of one get or set call, by type. */
typedef union {
    fmi3Float64 *get_real;
    const fmi3Float64 *set_real;
    fmi3Boolean *get_flag;
    const fmi3Boolean *set_flag;
} Values;

/* What a call does with the k-th value and its FMI 2.0 row. */
typedef fmi3Status (*RowVisit)(Instance *inst, const rg_variable *row, Values values, size_t k);

/* Visit the rows of the value references in order (each checked: its kind, not an output if set), the k-th value
 * with the k-th row; the worst status, the visits stopped at the first fmi3Error. */
static fmi3Status visit_rows(Instance *inst, const fmi3ValueReference vr[], size_t nvr, size_t nValues, rg3_kind kind,
                             int set, RowVisit visit, Values values)
{
    if (elements(vr, nvr) != nValues) {
        return too_few(inst, elements(vr, nvr), nValues);
    }
    fmi3Status status = fmi3OK;
    for (size_t i = 0, k = 0; i < nvr && status != fmi3Error; i++) {
        const rg3_variable *var = group(inst, vr[i], kind, set);
        if (var == NULL) {
            return fmi3Error;
        }
        for (int e = 0; e < var->count && status != fmi3Error; e++, k++) {
            fmi3Status one = visit(inst, &RG_VARIABLES[var->first_row + e], values, k);
            status = one > status ? one : status;
        }
    }
    return status;
}

static fmi3Status get_real(Instance *inst, const rg_variable *row, Values values, size_t k)
{
    values.get_real[k] = rg_model_get_real(&inst->model, row);
    return fmi3OK;
}

static fmi3Status set_real(Instance *inst, const rg_variable *row, Values values, size_t k)
{
    char why[RG_WHY_SIZE];
    return verdict(inst, rg_model_set_real(&inst->model, row, values.set_real[k], why), why);
}

static fmi3Status get_flag(Instance *inst, const rg_variable *row, Values values, size_t k)
{
    values.get_flag[k] = rg_model_get_flag(&inst->model, row) != 0;
    return fmi3OK;
}

static fmi3Status set_flag(Instance *inst, const rg_variable *row, Values values, size_t k)
{
    char why[RG_WHY_SIZE];
    return verdict(inst, rg_model_set_flag(&inst->model, row, values.set_flag[k], why), why);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    return visit_rows(instance, vr, nvr, nValues, RG3_FLOAT64, 0, get_real, (Values){.get_real = values});
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues)
{
    return visit_rows(instance, vr, nvr, nValues, RG3_FLOAT64, 1, set_real, (Values){.set_real = values});
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    return visit_rows(instance, vr, nvr, nValues, RG3_BOOLEAN, 0, get_flag, (Values){.get_flag = values});
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues)
{
    return visit_rows(instance, vr, nvr, nValues, RG3_BOOLEAN, 1, set_flag, (Values){.set_flag = values});
}

/* The structural parameters (array sizes) are compiled in: they read back, and can be "set" to themselves. */
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 values[],
                         size_t nValues)
{
    Instance *inst = instance;
    if (nvr != nValues) {
        return too_few(inst, nvr, nValues);
    }
    for (size_t i = 0; i < nvr; i++) {
        const rg3_variable *var = group(inst, vr[i], RG3_UINT64, 0);
        if (var == NULL) {
            return fmi3Error;
        }
        values[i] = (fmi3UInt64)var->count;
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 values[],
                         size_t nValues)
{
    Instance *inst = instance;
    if (nvr != nValues) {
        return too_few(inst, nvr, nValues);
    }
    for (size_t i = 0; i < nvr; i++) {
        const rg3_variable *var = group(inst, vr[i], RG3_UINT64, 1);
        if (var == NULL) {
            return fmi3Error;
        }
        if (values[i] != (fmi3UInt64)var->count) {
            char why[RG_MESSAGE_SIZE];
            snprintf(why, sizeof why, "%s is %d in this FMU (compiled in): build another with the size you need",
                     var->name, var->count);
            return refuse(inst, why);
        }
    }
    return fmi3OK;
}

/* Types this FMU has no variables of. */
#define NO_VARIABLES(function, type, qualifier)                                                               \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, qualifier type values[], \
                        size_t nValues)                                                                          \
    {                                                                                                            \
        (void)vr, (void)values, (void)nValues;                                                                   \
        return nvr == 0 ? fmi3OK : refuse(instance, "this FMU has no variables of that type");                   \
    }

NO_VARIABLES(fmi3GetFloat32, fmi3Float32, )
NO_VARIABLES(fmi3GetInt8, fmi3Int8, )
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8, )
NO_VARIABLES(fmi3GetInt16, fmi3Int16, )
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16, )
NO_VARIABLES(fmi3GetInt32, fmi3Int32, )
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32, )
NO_VARIABLES(fmi3GetInt64, fmi3Int64, )
NO_VARIABLES(fmi3GetString, fmi3String, )
NO_VARIABLES(fmi3SetFloat32, fmi3Float32, const)
NO_VARIABLES(fmi3SetInt8, fmi3Int8, const)
NO_VARIABLES(fmi3SetUInt8, fmi3UInt8, const)
NO_VARIABLES(fmi3SetInt16, fmi3Int16, const)
NO_VARIABLES(fmi3SetUInt16, fmi3UInt16, const)
NO_VARIABLES(fmi3SetInt32, fmi3Int32, const)
NO_VARIABLES(fmi3SetUInt32, fmi3UInt32, const)
NO_VARIABLES(fmi3SetInt64, fmi3Int64, const)
NO_VARIABLES(fmi3SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(instance, "this FMU has no variables of that type");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr == 0 ? fmi3OK : refuse(instance, "this FMU has no variables of that type");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr, (void)values;
    return nvr == 0 ? fmi3OK : refuse(instance, "this FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr, (void)values;
    return nvr == 0 ? fmi3OK : refuse(instance, "this FMU has no clocks");
}

/* ---- FMU state (the model keeps it: the same bytes as the FMI 2.0 layer's) ---------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    free(*state);
    *state = rg_model_snapshot(&((Instance *)instance)->model);
    return *state ? fmi3OK : refuse(instance, "not enough memory to save the FMU state");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    char why[RG_WHY_SIZE];
    return verdict(instance, rg_model_resume(&((Instance *)instance)->model, state, why), why);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    (void)instance;
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    char why[RG_WHY_SIZE];
    return verdict(instance, rg_saved_size(state, size, why), why);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    char why[RG_WHY_SIZE];
    return verdict(instance, rg_saved_serialize(state, bytes, size, why), why);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size, fmi3FMUState *state)
{
    char why[RG_WHY_SIZE];
    *state = rg_model_deserialize(&((Instance *)instance)->model, bytes, size, why);
    return *state ? fmi3OK : refuse(instance, why);
}

/* ---- what this FMU does not provide ------------------------------------------------------------- */
#define REFUSED(function, reason, ...) \
    fmi3Status function(fmi3Instance instance, __VA_ARGS__) { return refuse(instance, reason); }
#define REFUSED0(function, reason) \
    fmi3Status function(fmi3Instance instance) { return refuse(instance, reason); }
#define NO_PARTIAL "partial derivatives are not provided"
#define NO_CLOCKS "this FMU has no clocks"
#define NO_ME "this FMU supports co-simulation only"

#define UNUSED_ARGS __attribute__((unused))
REFUSED(fmi3GetNumberOfVariableDependencies, "variable dependencies are in the model description",
        fmi3ValueReference vr UNUSED_ARGS, size_t *n UNUSED_ARGS)
REFUSED(fmi3GetVariableDependencies, "variable dependencies are in the model description",
        fmi3ValueReference dependent UNUSED_ARGS, size_t a[] UNUSED_ARGS, fmi3ValueReference b[] UNUSED_ARGS,
        size_t c[] UNUSED_ARGS, fmi3DependencyKind d[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetDirectionalDerivative, NO_PARTIAL, const fmi3ValueReference u[] UNUSED_ARGS, size_t nu UNUSED_ARGS,
        const fmi3ValueReference k[] UNUSED_ARGS, size_t nk UNUSED_ARGS, const fmi3Float64 s[] UNUSED_ARGS,
        size_t ns UNUSED_ARGS, fmi3Float64 r[] UNUSED_ARGS, size_t nr UNUSED_ARGS)
REFUSED(fmi3GetAdjointDerivative, NO_PARTIAL, const fmi3ValueReference u[] UNUSED_ARGS, size_t nu UNUSED_ARGS,
        const fmi3ValueReference k[] UNUSED_ARGS, size_t nk UNUSED_ARGS, const fmi3Float64 s[] UNUSED_ARGS,
        size_t ns UNUSED_ARGS, fmi3Float64 r[] UNUSED_ARGS, size_t nr UNUSED_ARGS)
REFUSED0(fmi3EnterConfigurationMode, "the structural parameters are compiled in: build another FMU to change them")
REFUSED0(fmi3ExitConfigurationMode, "the structural parameters are compiled in: build another FMU to change them")
REFUSED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        fmi3Float64 i[] UNUSED_ARGS, fmi3IntervalQualifier q[] UNUSED_ARGS)
REFUSED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        fmi3UInt64 c[] UNUSED_ARGS, fmi3UInt64 r[] UNUSED_ARGS, fmi3IntervalQualifier q[] UNUSED_ARGS)
REFUSED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        fmi3Float64 s[] UNUSED_ARGS)
REFUSED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        fmi3UInt64 c[] UNUSED_ARGS, fmi3UInt64 r[] UNUSED_ARGS)
REFUSED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        const fmi3Float64 i[] UNUSED_ARGS)
REFUSED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        const fmi3UInt64 c[] UNUSED_ARGS, const fmi3UInt64 r[] UNUSED_ARGS)
REFUSED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        const fmi3Float64 s[] UNUSED_ARGS)
REFUSED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference v[] UNUSED_ARGS, size_t n UNUSED_ARGS,
        const fmi3UInt64 c[] UNUSED_ARGS, const fmi3UInt64 r[] UNUSED_ARGS)
REFUSED0(fmi3EvaluateDiscreteStates, "this FMU has no event mode (hasEventMode=false)")
REFUSED(fmi3UpdateDiscreteStates, "this FMU has no event mode (hasEventMode=false)", fmi3Boolean *a UNUSED_ARGS,
        fmi3Boolean *b UNUSED_ARGS, fmi3Boolean *c UNUSED_ARGS, fmi3Boolean *d UNUSED_ARGS, fmi3Boolean *e UNUSED_ARGS,
        fmi3Float64 *f UNUSED_ARGS)
REFUSED0(fmi3EnterEventMode, "this FMU has no event mode (hasEventMode=false)")
REFUSED0(fmi3EnterContinuousTimeMode, NO_ME)
REFUSED(fmi3CompletedIntegratorStep, NO_ME, fmi3Boolean n UNUSED_ARGS, fmi3Boolean *e UNUSED_ARGS,
        fmi3Boolean *t UNUSED_ARGS)
REFUSED(fmi3SetTime, NO_ME, fmi3Float64 t UNUSED_ARGS)
REFUSED(fmi3SetContinuousStates, NO_ME, const fmi3Float64 x[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetContinuousStateDerivatives, NO_ME, fmi3Float64 d[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetEventIndicators, NO_ME, fmi3Float64 e[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetContinuousStates, NO_ME, fmi3Float64 x[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetNominalsOfContinuousStates, NO_ME, fmi3Float64 x[] UNUSED_ARGS, size_t n UNUSED_ARGS)
REFUSED(fmi3GetNumberOfEventIndicators, NO_ME, size_t *n UNUSED_ARGS)
REFUSED(fmi3GetNumberOfContinuousStates, NO_ME, size_t *n UNUSED_ARGS)
REFUSED(fmi3GetOutputDerivatives, RG_NO_OUTPUT_DERIVATIVES, const fmi3ValueReference v[] UNUSED_ARGS,
        size_t n UNUSED_ARGS, const fmi3Int32 o[] UNUSED_ARGS, fmi3Float64 x[] UNUSED_ARGS, size_t nx UNUSED_ARGS)
REFUSED(fmi3ActivateModelPartition, "this FMU has no model partitions", fmi3ValueReference c UNUSED_ARGS,
        fmi3Float64 t UNUSED_ARGS)
