/*
 * The binary of a Python-runtime (pythonfmu) FMU: a C layer in front of pythonfmu's library that makes
 * it behave as railgreen's native FMUs do, with the generic plumbing they share (rg_fmi2.c) and the
 * model's generated <model>_config.h:
 *
 * - value references are checked against the variable table before they reach Python (an unknown one
 *   would raise in pythonfmu, which is fmi2Fatal and leaves its instance unusable);
 * - the slave reports a refused call by logging it (never by raising): the worst status logged during a
 *   call becomes the call's status (a refusal fmi2Error, a value not taken fmi2Warning), and a refused
 *   step's fmi2Discard is fmi2Error;
 * - serialized states are checked (RG_STATE_CHECK, where the model defines one) before pythonfmu sees
 *   them; calls nobody supports are refused with the native runtime's reasons;
 * - fmi2SetRealInputDerivatives, which pythonfmu 0.7.0 does not support (it logs "FMI function not
 *   supported" and returns fmi2Error), reaches a model that takes input derivatives (RG_CAN_INTERPOLATE_INPUTS,
 *   its canInterpolateInputs) through pythonfmu's fmi2SetReal: value references {RG_N_VARIABLES, vr}, values
 *   {order, derivative}, a pair no variable uses, which the model's slave (slave.py, set_real) takes apart;
 *   for any other model it is refused;
 * - pythonfmu 0.7.0's teardown is made safe (see the README, "Python runtime"): at process exit its
 *   static std::shared_ptr<PyState> is destroyed first and its library destructor then assigns to the
 *   freed object (a use-after-free that corrupts glibc's heap lists). This shim releases that state
 *   itself, once, in an exit handler that runs before both: pythonfmu's library and this shim are
 *   loaded once and never unloaded (RTLD_NODELETE), so the handler stays valid until exit;
 * (The other pythonfmu 0.7.0 bug, the reference findClass takes from the slave module's namespace at each
 * fmi2Instantiate, is made good in the generated entry module itself, railgreen.build.entry_module: only
 * code that findClass runs can do it at the right time.)
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "rg_fmi2.h"
#include MODEL_CONFIG

#ifndef INNER_LIBRARY
#error "compile with -DINNER_LIBRARY=\"file name of the pythonfmu library\""
#endif
#ifndef RG_CAN_INTERPOLATE_INPUTS
#define RG_CAN_INTERPOLATE_INPUTS 0 /* the model's configuration says whether it takes input derivatives */
#endif

typedef struct {
    fmi2Component inner;             /* pythonfmu's instance */
    fmi2CallbackFunctions callbacks; /* what pythonfmu gets: our logger, this shim as its environment */
    fmi2CallbackFunctions master;
    char name[128];
    fmi2Status logged; /* the worst status logged during the current call */
    fmi2Boolean logging_on; /* the master's debug logging: pythonfmu logs everything to the shim, which needs its
                             * errors to answer fmi2Error, and forwards OK messages only when this is on */
} Shim;

static void *inner_library = NULL;

/* Exit handler: pythonfmu's own release of its interpreter state, before its static destructor runs. */
static void release_python_state(void)
{
    void (*finalize)(void) = (void (*)(void))dlsym(inner_library, "finalizePythonInterpreter");
    if (finalize != NULL) {
        finalize();
    }
}

/* Keep this library loaded until exit (its exit handler must stay valid). */
static void pin_self(const char *own_path)
{
    dlopen(own_path, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
}

/* Load pythonfmu's library from this library's own folder, once per process; NULL on failure (logged). */
static void *load_inner(const fmi2CallbackFunctions *functions, fmi2String instanceName)
{
    if (inner_library != NULL) {
        return inner_library;
    }
    Dl_info info;
    char path[4096];
    if (dladdr((void *)&load_inner, &info) == 0 || info.dli_fname == NULL) {
        return NULL;
    }
    const char *slash = strrchr(info.dli_fname, '/');
    size_t folder = slash ? (size_t)(slash - info.dli_fname + 1) : 0;
    if (folder + strlen(INNER_LIBRARY) + 1 > sizeof(path)) {
        return NULL;
    }
    memcpy(path, info.dli_fname, folder);
    strcpy(path + folder, INNER_LIBRARY);
    inner_library = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (inner_library == NULL) {
        rg_log(functions, instanceName, fmi2Fatal, "cannot load the Python runtime library %s: %s", path, dlerror());
        return NULL;
    }
    pin_self(info.dli_fname);
    atexit(release_python_state); /* registered after pythonfmu's static objects: runs before their destructors */
    return inner_library;
}

#define INNER(name) ((name##TYPE *)dlsym(inner_library, #name))

static void shim_logger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *shim = environment;
    if (status > shim->logged && status != fmi2Pending) {
        shim->logged = status;
    }
    if (shim->master.logger != NULL && (status != fmi2OK || shim->logging_on)) {
        char text[2048];
        va_list args;
        va_start(args, message);
        vsnprintf(text, sizeof text, message, args);
        va_end(args);
        shim->master.logger(shim->master.componentEnvironment, instanceName, status, category, "%s", text);
    }
}

/* The status of a forwarded call: its own, or worse if the slave logged worse; Discard (a refused step) is Error. */
static fmi2Status outcome(const Shim *shim, fmi2Status status)
{
    if (status == fmi2Discard) {
        status = fmi2Error;
    }
    return shim->logged > status ? shim->logged : status;
}

#define FORWARD(shim, call) (((Shim *)(shim))->logged = fmi2OK, outcome((Shim *)(shim), (call)))

static fmi2Status refuse(Shim *shim, const char *why)
{
    rg_log(&shim->master, shim->name, fmi2Error, "%s", why);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (load_inner(functions, instanceName) == NULL) {
        return NULL;
    }
    Shim *shim = calloc(1, sizeof *shim);
    if (shim == NULL) {
        return NULL;
    }
    shim->master = *functions;
    shim->callbacks = *functions;
    shim->callbacks.logger = shim_logger;
    shim->callbacks.componentEnvironment = shim;
    snprintf(shim->name, sizeof shim->name, "%s", instanceName ? instanceName : "");
    shim->logging_on = loggingOn;
    shim->inner = INNER(fmi2Instantiate)(instanceName, fmuType, fmuGUID, fmuResourceLocation, &shim->callbacks,
                                         visible, fmi2True);
    if (shim->inner == NULL) {
        free(shim);
        return NULL;
    }
    return shim;
}

void fmi2FreeInstance(fmi2Component c)
{
    Shim *shim = c;
    if (shim != NULL) {
        INNER(fmi2FreeInstance)(shim->inner);
        free(shim);
    }
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    char why[RG_MESSAGE_SIZE];
    if (rg_check_categories(n, categories, why) != fmi2OK) {
        return refuse(c, why);
    }
    ((Shim *)c)->logging_on = on; /* pythonfmu keeps logging every category to the shim (fmi2Instantiate) */
    (void)n, (void)categories;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    return FORWARD(c, INNER(fmi2SetupExperiment)(((Shim *)c)->inner, toleranceDefined, tolerance, startTime,
                                                 stopTimeDefined, stopTime));
}

#define FORWARD_PLAIN(function)                                   \
    fmi2Status function(fmi2Component c)                          \
    {                                                             \
        return FORWARD(c, INNER(function)(((Shim *)c)->inner));   \
    }

FORWARD_PLAIN(fmi2EnterInitializationMode)
FORWARD_PLAIN(fmi2ExitInitializationMode)
FORWARD_PLAIN(fmi2Terminate)
FORWARD_PLAIN(fmi2Reset)

/* Element by element, each value reference checked first (as the native runtime does). */
#define FORWARD_ACCESS(kind, type, code, set, qualifier)                                                       \
    fmi2Status fmi2##kind(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qualifier type value[])   \
    {                                                                                                          \
        Shim *shim = c;                                                                                        \
        fmi2Status status = fmi2OK;                                                                            \
        for (size_t i = 0; i < nvr && status != fmi2Error; i++) {                                              \
            char why[RG_MESSAGE_SIZE];                                                                         \
            if (rg_variable_of(RG_VARIABLES, RG_N_VARIABLES, vr[i], code, set, why) == NULL) {                 \
                return refuse(shim, why);                                                                      \
            }                                                                                                  \
            fmi2Status one = FORWARD(shim, INNER(fmi2##kind)(shim->inner, &vr[i], 1, &value[i]));              \
            status = one > status ? one : status;                                                              \
        }                                                                                                      \
        return status;                                                                                         \
    }

FORWARD_ACCESS(GetReal, fmi2Real, RG_REAL, 0, )
FORWARD_ACCESS(SetReal, fmi2Real, RG_REAL, 1, const)
FORWARD_ACCESS(GetBoolean, fmi2Boolean, RG_BOOLEAN, 0, )
FORWARD_ACCESS(SetBoolean, fmi2Boolean, RG_BOOLEAN, 1, const)

/* This runtime's models have no Integer or String variables. */
#define NO_VARIABLES(function, type, qualifier, name)                                                          \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qualifier type value[])   \
    {                                                                                                         \
        (void)vr, (void)value;                                                                                \
        return nvr == 0 ? fmi2OK : refuse(c, "this FMU has no " name " variables");                           \
    }

NO_VARIABLES(fmi2GetInteger, fmi2Integer, , "Integer")
NO_VARIABLES(fmi2SetInteger, fmi2Integer, const, "Integer")
NO_VARIABLES(fmi2GetString, fmi2String, , "String")
NO_VARIABLES(fmi2SetString, fmi2String, const, "String")

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return FORWARD(c, INNER(fmi2GetFMUstate)(((Shim *)c)->inner, state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    if (state == NULL) {
        return refuse(c, "FMU state rejected: null state");
    }
    return FORWARD(c, INNER(fmi2SetFMUstate)(((Shim *)c)->inner, state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    if (state == NULL || *state == NULL) {
        return fmi2OK;
    }
    return FORWARD(c, INNER(fmi2FreeFMUstate)(((Shim *)c)->inner, state));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    if (state == NULL) {
        return refuse(c, "no FMU state to measure (null state)");
    }
    return FORWARD(c, INNER(fmi2SerializedFMUstateSize)(((Shim *)c)->inner, state, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    size_t needed = 0;
    if (state == NULL) {
        return refuse(c, "no FMU state to serialize (null state)");
    }
    if (fmi2SerializedFMUstateSize(c, state, &needed) != fmi2OK) {
        return fmi2Error;
    }
    if (size < needed) {
        return refuse(c, "buffer too small for the serialized FMU state");
    }
    return FORWARD(c, INNER(fmi2SerializeFMUstate)(((Shim *)c)->inner, state, bytes, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
#ifdef RG_STATE_CHECK
    char why[RG_MESSAGE_SIZE];
    if (RG_STATE_CHECK((const unsigned char *)bytes, size, why, sizeof why) != 0) {
        return refuse(c, why);
    }
#endif
    return FORWARD(c, INNER(fmi2DeSerializeFMUstate)(((Shim *)c)->inner, bytes, size, state));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    return FORWARD(c, INNER(fmi2DoStep)(((Shim *)c)->inner, currentCommunicationPoint, communicationStepSize,
                                        noSetFMUStatePriorToCurrentCommunicationPoint));
}

/* ---- what no railgreen FMU supports (input derivatives: what only some do) ------------------------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nUnknown,
                                        const fmi2ValueReference known[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)unknown, (void)nUnknown, (void)known, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return refuse(c, RG_NO_DIRECTIONAL);
}

/* Element by element as fmi2SetReal, each value reference checked first; the slave applies the model's rules. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
#if RG_CAN_INTERPOLATE_INPUTS
    Shim *shim = c;
    fmi2Status status = fmi2OK;
    for (size_t i = 0; i < nvr && status != fmi2Error; i++) {
        char why[RG_MESSAGE_SIZE];
        if (rg_variable_of(RG_VARIABLES, RG_N_VARIABLES, vr[i], RG_REAL, 0, why) == NULL) {
            return refuse(shim, why);
        }
        const fmi2ValueReference channel[2] = {RG_N_VARIABLES, vr[i]};
        const fmi2Real values[2] = {(fmi2Real)order[i], value[i]};
        fmi2Status one = FORWARD(shim, INNER(fmi2SetReal)(shim->inner, channel, 2, values));
        status = one > status ? one : status;
    }
    return status;
#else
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, RG_NO_INPUT_DERIVATIVES);
#endif
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, RG_NO_OUTPUT_DERIVATIVES);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return refuse(c, RG_NO_CANCEL); }

#define NO_STATUS(function, type)                                            \
    fmi2Status function(fmi2Component c, const fmi2StatusKind s, type *value) \
    {                                                                        \
        (void)s, (void)value;                                                \
        return refuse(c, RG_NO_STATUS);                                      \
    }

NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetRealStatus, fmi2Real)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetBooleanStatus, fmi2Boolean)
NO_STATUS(fmi2GetStringStatus, fmi2String)
