/*
 * FMI 2.0 co-simulation status shim for the RailTrack FMU (Python runtime).
 *
 * pythonfmu's C layer can only report a refused step as fmi2Discard (do_step returned False) or
 * fmi2Fatal (a Python exception). The RailTrack slave refuses a step only for an error of the
 * master (a step that is not a multiple of dt, a non-finite input), and logs why, so this shim
 * forwards every FMI call to the pythonfmu library shipped beside it (INNER_LIBRARY, same folder)
 * and turns the fmi2Discard of fmi2DoStep into fmi2Error. Everything else passes through untouched.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef INNER_LIBRARY
#error "compile with -DINNER_LIBRARY=\"file name of the pythonfmu library\""
#endif

static void *inner = NULL;

/* Load the pythonfmu library from this library's own folder; NULL (with a message) on failure. */
static void *load_inner(const fmi2CallbackFunctions *functions, fmi2String instanceName)
{
    if (inner != NULL) {
        return inner;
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
    inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (inner == NULL && functions != NULL && functions->logger != NULL) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                          "cannot load the Python runtime library %s: %s", path, dlerror());
    }
    return inner;
}

#define INNER(name) ((name##TYPE *)dlsym(inner, #name))

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (load_inner(functions, instanceName) == NULL) {
        return NULL;
    }
    return INNER(fmi2Instantiate)(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) { INNER(fmi2FreeInstance)(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    return INNER(fmi2SetDebugLogging)(c, on, n, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    return INNER(fmi2SetupExperiment)(c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return INNER(fmi2EnterInitializationMode)(c); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return INNER(fmi2ExitInitializationMode)(c); }
fmi2Status fmi2Terminate(fmi2Component c) { return INNER(fmi2Terminate)(c); }
fmi2Status fmi2Reset(fmi2Component c) { return INNER(fmi2Reset)(c); }

#define FORWARD_ACCESS(kind, type)                                                                          \
    fmi2Status fmi2Get##kind(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[])      \
    {                                                                                                        \
        return INNER(fmi2Get##kind)(c, vr, nvr, value);                                                      \
    }                                                                                                        \
    fmi2Status fmi2Set##kind(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const type value[]) \
    {                                                                                                        \
        return INNER(fmi2Set##kind)(c, vr, nvr, value);                                                      \
    }

FORWARD_ACCESS(Real, fmi2Real)
FORWARD_ACCESS(Integer, fmi2Integer)
FORWARD_ACCESS(Boolean, fmi2Boolean)
FORWARD_ACCESS(String, fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) { return INNER(fmi2GetFMUstate)(c, state); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { return INNER(fmi2SetFMUstate)(c, state); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) { return INNER(fmi2FreeFMUstate)(c, state); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    return INNER(fmi2SerializedFMUstateSize)(c, state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    return INNER(fmi2SerializeFMUstate)(c, state, bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    return INNER(fmi2DeSerializeFMUstate)(c, bytes, size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nUnknown,
                                        const fmi2ValueReference known[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    return INNER(fmi2GetDirectionalDerivative)(c, unknown, nUnknown, known, nKnown, dvKnown, dvUnknown);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    return INNER(fmi2SetRealInputDerivatives)(c, vr, nvr, order, value);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    return INNER(fmi2GetRealOutputDerivatives)(c, vr, nvr, order, value);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    fmi2Status status = INNER(fmi2DoStep)(c, currentCommunicationPoint, communicationStepSize,
                                          noSetFMUStatePriorToCurrentCommunicationPoint);
    return status == fmi2Discard ? fmi2Error : status; /* a refusal is the master's error, already logged */
}

fmi2Status fmi2CancelStep(fmi2Component c) { return INNER(fmi2CancelStep)(c); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return INNER(fmi2GetStatus)(c, s, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    return INNER(fmi2GetRealStatus)(c, s, value);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return INNER(fmi2GetIntegerStatus)(c, s, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    return INNER(fmi2GetBooleanStatus)(c, s, value);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return INNER(fmi2GetStringStatus)(c, s, value);
}
