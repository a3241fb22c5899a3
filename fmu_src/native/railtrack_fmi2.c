/*
 * railgreen native runtime: the FMI 2.0 co-simulation functions of the RailTrack FMU.
 *
 * The C twin of fmu_src/railtrack_slave.py, with the same variables (railtrack_config.h, generated
 * from the same list as modelDescription.xml) and behaviour: static-equilibrium start, outputs
 * evaluated lazily from the current inputs, steps that are integer multiples of the kernel dt, the
 * delayed-input coupling mode, state get/set/serialize, reset. A refused step or state returns
 * fmi2Error; its reason goes to the logger whether or not debug logging is on. Instances share the
 * expanded kernel (read-only after loading).
 */
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "rail_stream.h"
#include "railtrack_variables.h"
#include "railtrack_config.h"

#define STATE_MAGIC "RGNSTATE"
#define STATE_VERSION 2u
#define N RG_CONTACTS
#define N_OBS RG_OBSERVERS
#define MESSAGE_SIZE 512

typedef struct {
    fmi2CallbackFunctions callbacks;
    char name[128];
    int logging_on;
    const rg_kernel *kernel;
    int start_static, cross_coupling, delayed_inputs;
    double F[N], x[N], v[N], x_obs[N_OBS + 1];
    rg_stream stream;
    int stream_ready, initialized;
    int outputs_valid, coupling_valid;
    double outputs[N + N_OBS], coupling[3 * N];
    int64_t steps_done;
    double started_with[3 * N]; /* (F, x, v) the stream was started from */
    char problem[MESSAGE_SIZE];  /* why the last input was refused (reported at the next step) */
} Instance;

typedef struct {
    size_t size;
    unsigned char bytes[];
} SavedState;

/* ---- shared kernel ------------------------------------------------------------------------------ */
static pthread_mutex_t kernel_lock = PTHREAD_MUTEX_INITIALIZER;
static rg_kernel shared_kernel;
static int kernel_users = 0;

static const rg_kernel *acquire_kernel(const char *path, char *error, size_t size)
{
    const rg_kernel *result = NULL;
    pthread_mutex_lock(&kernel_lock);
    if (kernel_users == 0 && rg_kernel_load(&shared_kernel, path, error, size) != 0) {
        pthread_mutex_unlock(&kernel_lock);
        return NULL;
    }
    if (strcmp(shared_kernel.hash, RG_KERNEL_HASH) != 0) {
        snprintf(error, size, "kernel file %s was built for %.12s, this FMU expects %.12s", path, shared_kernel.hash,
                 RG_KERNEL_HASH);
        if (kernel_users == 0) {
            rg_kernel_free(&shared_kernel);
        }
    } else {
        kernel_users++;
        result = &shared_kernel;
    }
    pthread_mutex_unlock(&kernel_lock);
    return result;
}

static void release_kernel(void)
{
    pthread_mutex_lock(&kernel_lock);
    if (--kernel_users == 0) {
        rg_kernel_free(&shared_kernel);
    }
    pthread_mutex_unlock(&kernel_lock);
}

/* ---- logging ------------------------------------------------------------------------------------ */
static void log_message(const fmi2CallbackFunctions *callbacks, const char *name, fmi2Status status,
                        const char *category, const char *format, ...)
{
    if (callbacks == NULL || callbacks->logger == NULL) {
        return;
    }
    char message[2 * MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    callbacks->logger(callbacks->componentEnvironment, name, status, category, "%s", message);
}

/* Errors are always logged (they explain an fmi2Error), whatever the debug-logging setting. */
#define LOG_ERROR(inst, ...) log_message(&(inst)->callbacks, (inst)->name, fmi2Error, "logStatusError", __VA_ARGS__)

static fmi2Status refuse(Instance *inst, const char *format, const char *detail)
{
    LOG_ERROR(inst, format, detail);
    return fmi2Error;
}

/* ---- instance state ----------------------------------------------------------------------------- */
static double *real_slot(Instance *inst, const rg_variable *var)
{
    switch (var->attribute) {
    case RG_ATTR_X_OBS: return &inst->x_obs[var->index];
    case RG_ATTR_F: return &inst->F[var->index];
    case RG_ATTR_X: return &inst->x[var->index];
    case RG_ATTR_V: return &inst->v[var->index];
    default: return NULL;
    }
}

static int *boolean_slot(Instance *inst, const rg_variable *var)
{
    switch (var->attribute) {
    case RG_ATTR_START_STATIC: return &inst->start_static;
    case RG_ATTR_CROSS_COUPLING: return &inst->cross_coupling;
    case RG_ATTR_DELAYED_INPUTS: return &inst->delayed_inputs;
    default: return NULL;
    }
}

/* Start values of all variables, no stream, not initialized: a new instance. */
static void set_defaults(Instance *inst)
{
    for (int vr = 0; vr < RG_N_VARIABLES; vr++) {
        const rg_variable *var = &RG_VARIABLES[vr];
        if (var->kind == RG_BOOLEAN) {
            *boolean_slot(inst, var) = var->start != 0.0;
        } else if (var->causality != RG_OUTPUT) {
            *real_slot(inst, var) = var->start;
        }
    }
    inst->stream_ready = inst->initialized = 0;
    inst->outputs_valid = inst->coupling_valid = 0;
    inst->steps_done = 0;
    inst->problem[0] = '\0';
}

static void start_stream(Instance *inst)
{
    memcpy(inst->stream.observers, inst->x_obs, (size_t)N_OBS * sizeof(double));
    inst->stream.cross_coupling = inst->cross_coupling;
    rg_stream_start(&inst->stream, inst->F, inst->x, inst->start_static, inst->delayed_inputs ? inst->v : NULL);
    memcpy(inst->started_with, inst->F, sizeof inst->F);
    memcpy(inst->started_with + N, inst->x, sizeof inst->x);
    memcpy(inst->started_with + 2 * N, inst->v, sizeof inst->v);
    inst->stream_ready = 1;
    inst->outputs_valid = inst->coupling_valid = 0;
}

static void exit_initialization(Instance *inst)
{
    start_stream(inst);
    inst->initialized = 1;
}

/* In initialization mode outputs show the start under the current inputs. */
static void ensure_started(Instance *inst)
{
    if (!inst->initialized) {
        start_stream(inst);
    }
}

static const double *outputs(Instance *inst)
{
    ensure_started(inst);
    if (!inst->outputs_valid) {
        if (inst->delayed_inputs && inst->steps_done) {
            rg_stream_previous_displacements(&inst->stream, inst->outputs); /* at the time of the delayed inputs */
        } else {
            rg_stream_displacements(&inst->stream, inst->outputs);
        }
        inst->outputs_valid = 1;
    }
    return inst->outputs;
}

static const double *coupling(Instance *inst)
{
    ensure_started(inst);
    if (!inst->coupling_valid) {
        int64_t known = inst->delayed_inputs && inst->steps_done ? 1 : 0;
        const double *speeds = inst->delayed_inputs ? inst->v : NULL;
        double predicted[N], c0[N], c1[N];
        rg_stream_predicted(&inst->stream, known, speeds, predicted);
        rg_stream_compliances(&inst->stream, known, speeds, c0, c1);
        for (int i = 0; i < N; i++) {
            inst->coupling[3 * i] = predicted[i];
            inst->coupling[3 * i + 1] = c0[i];
            inst->coupling[3 * i + 2] = c1[i];
        }
        inst->coupling_valid = 1;
    }
    return inst->coupling;
}

/* ---- FMU state: versioned bytes ----------------------------------------------------------------- */
typedef struct {
    unsigned char *at;
    const unsigned char *end;
} Cursor;

static int put(Cursor *c, const void *data, size_t size)
{
    if (c->at == NULL || (size_t)(c->end - c->at) < size) {
        return -1;
    }
    memcpy(c->at, data, size);
    c->at += size;
    return 0;
}

typedef struct {
    char magic[8];
    uint32_t version, contacts, observers, reserved;
    int64_t n_lags, head, interval, steps_done;
    int32_t start_static, cross_coupling, delayed_inputs, pad;
    char kernel[RG_HASH_LENGTH];
} StateHeader;

static size_t state_size(const Instance *inst)
{
    size_t ring = (size_t)(N * inst->kernel->n_lags);
    return sizeof(StateHeader) + sizeof(double) * (2 * ring + 4 * N + 3 * N + N_OBS + 3 * N);
}

static SavedState *save_state(Instance *inst)
{
    if (!inst->initialized) {
        exit_initialization(inst);
    }
    size_t size = state_size(inst), ring = (size_t)(N * inst->kernel->n_lags);
    SavedState *saved = malloc(sizeof(SavedState) + size);
    if (saved == NULL) {
        return NULL;
    }
    saved->size = size;
    const rg_stream *s = &inst->stream;
    StateHeader h = {.version = STATE_VERSION, .contacts = N, .observers = N_OBS, .n_lags = inst->kernel->n_lags,
                     .head = s->head, .interval = s->interval, .steps_done = inst->steps_done,
                     .start_static = inst->start_static, .cross_coupling = inst->cross_coupling,
                     .delayed_inputs = inst->delayed_inputs};
    memcpy(h.magic, STATE_MAGIC, 8);
    memcpy(h.kernel, inst->kernel->hash, RG_HASH_LENGTH);
    Cursor c = {saved->bytes, saved->bytes + size};
    int failed = put(&c, &h, sizeof h) || put(&c, s->force, ring * sizeof(double)) ||
                 put(&c, s->position, ring * sizeof(double)) || put(&c, s->inputs, 2 * N * sizeof(double)) ||
                 put(&c, s->anchor, 2 * N * sizeof(double)) || put(&c, inst->F, sizeof inst->F) ||
                 put(&c, inst->x, sizeof inst->x) || put(&c, inst->v, sizeof inst->v) ||
                 put(&c, inst->x_obs, N_OBS * sizeof(double)) || put(&c, inst->started_with, sizeof inst->started_with);
    if (failed) {
        free(saved);
        return NULL;
    }
    return saved;
}

static const char *check_header(const Instance *inst, const StateHeader *h)
{
    if (memcmp(h->magic, STATE_MAGIC, 8) != 0) {
        return "not a railgreen native state (bad magic)";
    }
    if (h->version != STATE_VERSION) {
        return "state version differs from this runtime's";
    }
    if (h->contacts != N || h->observers != N_OBS || h->n_lags != inst->kernel->n_lags ||
        memcmp(h->kernel, inst->kernel->hash, RG_HASH_LENGTH) != 0) {
        return "state belongs to another kernel or number of contacts/observers";
    }
    if (h->head < 0 || h->head >= h->n_lags || h->interval < 1 || (double)h->interval > RG_LONGEST_RAMP ||
        h->steps_done < 0) {
        return "state counters out of range (corrupt state)";
    }
    return NULL;
}

/* Size and header of state bytes for this instance (initialised first, as the Python runtime does). */
static fmi2Status accept_state(Instance *inst, const unsigned char *bytes, size_t size, StateHeader *h)
{
    if (!inst->initialized) {
        exit_initialization(inst);
    }
    if (size != state_size(inst)) {
        LOG_ERROR(inst, "FMU state rejected: %zu bytes, expected %zu", size, state_size(inst));
        return fmi2Error;
    }
    memcpy(h, bytes, sizeof *h);
    const char *problem = check_header(inst, h);
    return problem ? refuse(inst, "FMU state rejected: %s", problem) : fmi2OK;
}

static fmi2Status restore_state(Instance *inst, const unsigned char *bytes, size_t size)
{
    StateHeader h;
    if (accept_state(inst, bytes, size, &h) != fmi2OK) {
        return fmi2Error;
    }
    size_t count = (size - sizeof h) / sizeof(double), ring = (size_t)(N * inst->kernel->n_lags);
    double *values = malloc(count * sizeof(double));
    if (values == NULL) {
        return refuse(inst, "FMU state rejected: %s", "out of memory");
    }
    memcpy(values, bytes + sizeof h, count * sizeof(double));
    for (size_t i = 0; i < count; i++) {
        if (!isfinite(values[i])) {
            free(values);
            return refuse(inst, "FMU state rejected: %s", "non-finite values (corrupt state)");
        }
    }
    const double *at = values;
    rg_stream_restore(&inst->stream, at, at + ring, at + 2 * ring, at + 2 * ring + 2 * N, h.head, h.interval);
    at += 2 * ring + 4 * N;
    memcpy(inst->F, at, sizeof inst->F);
    memcpy(inst->x, at + N, sizeof inst->x);
    memcpy(inst->v, at + 2 * N, sizeof inst->v);
    memcpy(inst->x_obs, at + 3 * N, N_OBS * sizeof(double));
    memcpy(inst->started_with, at + 3 * N + N_OBS, sizeof inst->started_with);
    free(values);
    memcpy(inst->stream.observers, inst->x_obs, (size_t)N_OBS * sizeof(double));
    inst->start_static = h.start_static != 0;
    inst->cross_coupling = inst->stream.cross_coupling = h.cross_coupling != 0;
    inst->delayed_inputs = h.delayed_inputs != 0;
    inst->steps_done = h.steps_done;
    inst->problem[0] = '\0';
    inst->outputs_valid = inst->coupling_valid = 0;
    return fmi2OK;
}

/* ---- FMI 2.0: common functions ------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                  "logAll"};
    Instance *inst = c;
    for (size_t i = 0; i < nCategories; i++) {
        int found = 0;
        for (size_t k = 0; k < sizeof known / sizeof known[0]; k++) {
            found |= categories[i] != NULL && strcmp(categories[i], known[k]) == 0;
        }
        if (!found) {
            return refuse(inst, "unknown log category %s", categories[i] ? categories[i] : "(null)");
        }
    }
    inst->logging_on = loggingOn;
    return fmi2OK;
}

/* Folder of a file: URI (file:///a/b, file:/a/b, file://localhost/a/b; %XX decoded) into `out`. */
static int resource_folder(const char *uri, char *out, size_t size)
{
    const char *path = uri;
    if (strncmp(path, "file://localhost/", 17) == 0) {
        path += 16;
    } else if (strncmp(path, "file:///", 8) == 0) {
        path += 7;
    } else if (strncmp(path, "file:/", 6) == 0) {
        path += 5;
    } else if (strncmp(path, "file:", 5) == 0) {
        return -1;
    }
    size_t n = 0;
    for (; *path != '\0' && n + 1 < size; path++) {
        unsigned int byte;
        if (path[0] == '%' && sscanf(path + 1, "%2x", &byte) == 1) {
            out[n++] = (char)byte;
            path += 2;
        } else {
            out[n++] = *path;
        }
    }
    if (*path != '\0') {
        return -1;
    }
    while (n > 0 && out[n - 1] == '/') {
        n--;
    }
    out[n] = '\0';
    return 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    const char *name = instanceName ? instanceName : "RailTrack";
    char folder[4096], path[4200], error[2 * sizeof path];
    if (fmuType != fmi2CoSimulation) {
        log_message(functions, name, fmi2Error, "logStatusError", "this FMU supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, RG_GUID) != 0) {
        log_message(functions, name, fmi2Error, "logStatusError", "GUID %s does not match this FMU's %s",
                    fmuGUID ? fmuGUID : "(null)", RG_GUID);
        return NULL;
    }
    if (fmuResourceLocation == NULL || resource_folder(fmuResourceLocation, folder, sizeof folder) != 0) {
        log_message(functions, name, fmi2Error, "logStatusError", "resource location %s is not a file: URI",
                    fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    snprintf(path, sizeof path, "%s/%s", folder, RG_KERNEL_FILE);
    const rg_kernel *kernel = acquire_kernel(path, error, sizeof error);
    if (kernel == NULL) {
        log_message(functions, name, fmi2Error, "logStatusError", "%s", error);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL || rg_stream_init(&inst->stream, kernel, N, N_OBS, RG_OBSERVER_POSITIONS, 1) != 0) {
        log_message(functions, name, fmi2Error, "logStatusError", "not enough memory for a RailTrack instance");
        free(inst);
        release_kernel();
        return NULL;
    }
    inst->callbacks = *functions;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->logging_on = loggingOn;
    inst->kernel = kernel;
    set_defaults(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) {
        return;
    }
    rg_stream_free(&inst->stream);
    free(inst);
    release_kernel();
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
    exit_initialization(c);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    set_defaults(c);
    return fmi2OK;
}

/* ---- variables ---------------------------------------------------------------------------------- */
static const rg_variable *variable(Instance *inst, fmi2ValueReference vr, rg_kind kind)
{
    if (vr >= RG_N_VARIABLES || RG_VARIABLES[vr].kind != kind) {
        LOG_ERROR(inst, "value reference %u is not a %s variable of this FMU", vr,
                  kind == RG_REAL ? "Real" : "Boolean");
        return NULL;
    }
    return &RG_VARIABLES[vr];
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_REAL);
        if (var == NULL) {
            return fmi2Error;
        }
        if (var->attribute == RG_ATTR_W) {
            value[i] = outputs(inst)[var->index];
        } else if (var->attribute == RG_ATTR_COUPLING) {
            value[i] = coupling(inst)[var->index];
        } else {
            value[i] = *real_slot(inst, var);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_REAL);
        if (var == NULL) {
            return fmi2Error;
        }
        if (var->causality == RG_OUTPUT) {
            return refuse(inst, "%s is an output and cannot be set", var->name);
        }
        if (!isfinite(value[i])) {  /* kept, and the next step is refused (as the Python runtime does) */
            snprintf(inst->problem, sizeof inst->problem, "%s = %s is not finite; the last valid value is kept",
                     var->name, isnan(value[i]) ? "nan" : (value[i] > 0 ? "inf" : "-inf"));
            LOG_ERROR(inst, "%s", inst->problem);
            continue;
        }
        *real_slot(inst, var) = value[i];
        inst->coupling_valid = 0;
        if (inst->stream_ready && (var->attribute == RG_ATTR_F || var->attribute == RG_ATTR_X)) {
            rg_stream_set_inputs(&inst->stream, inst->F, inst->x);
            inst->outputs_valid = 0;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_BOOLEAN);
        if (var == NULL) {
            return fmi2Error;
        }
        value[i] = *boolean_slot(inst, var) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        const rg_variable *var = variable(inst, vr[i], RG_BOOLEAN);
        if (var == NULL) {
            return fmi2Error;
        }
        *boolean_slot(inst, var) = value[i] != fmi2False;
    }
    return fmi2OK;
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

/* ---- FMU state ---------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Instance *inst = c;
    free(*state);  /* a state passed back in is overwritten (FMI 2.0, 2.1.8) */
    *state = save_state(inst);
    return *state ? fmi2OK : refuse(inst, "%s", "not enough memory to save the FMU state");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    const SavedState *saved = state;
    if (saved == NULL) {
        return refuse(c, "%s", "FMU state rejected: null state");
    }
    return restore_state(c, saved->bytes, saved->size);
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
    if (state == NULL) {
        return refuse(c, "%s", "no FMU state to measure (null state)");
    }
    *size = ((const SavedState *)state)->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    const SavedState *saved = state;
    if (saved == NULL) {
        return refuse(c, "%s", "no FMU state to serialize (null state)");
    }
    if (size < saved->size) {
        return refuse(c, "%s", "buffer too small for the serialized FMU state");
    }
    memcpy(bytes, saved->bytes, saved->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    Instance *inst = c;
    StateHeader h;
    if (accept_state(inst, (const unsigned char *)bytes, size, &h) != fmi2OK) {
        return fmi2Error;
    }
    SavedState *saved = malloc(sizeof(SavedState) + size);
    if (saved == NULL) {
        return refuse(inst, "%s", "not enough memory for the FMU state");
    }
    saved->size = size;
    memcpy(saved->bytes, bytes, size);
    *state = saved;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return refuse(c, "%s", "directional derivatives are not provided (providesDirectionalDerivative=false)");
}

/* ---- co-simulation ------------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, "%s", "input derivatives are not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, "%s", "output derivatives are not provided (maxOutputDerivativeOrder=0)");
}

static fmi2Status delayed_step(Instance *inst, double time, double samples)
{
    if (samples != 1) {
        LOG_ERROR(inst, "step at t = %s refused: with delayed_inputs the communication step must be exactly the "
                  "kernel time step %s s", rg_format_real(time).text, rg_format_real(inst->kernel->dt).text);
        return fmi2Error;
    }
    double now[3 * N];
    memcpy(now, inst->F, sizeof inst->F);
    memcpy(now + N, inst->x, sizeof inst->x);
    memcpy(now + 2 * N, inst->v, sizeof inst->v);
    if (inst->steps_done == 0 && memcmp(now, inst->started_with, sizeof now) != 0) {
        start_stream(inst); /* the master set the inputs after initialization: start from those */
    }
    rg_stream_set_inputs(&inst->stream, inst->F, inst->x);
    rg_stream_advance(&inst->stream, 1);
    inst->steps_done++;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = c;
    inst->coupling_valid = 0;
    if (inst->problem[0] != '\0') {
        LOG_ERROR(inst, "step at t = %s refused: %s", rg_format_real(currentCommunicationPoint).text, inst->problem);
        inst->problem[0] = '\0';
        return fmi2Error;
    }
    double samples;
    char why[MESSAGE_SIZE];
    if (rg_step_samples(communicationStepSize, inst->kernel->dt, &samples, why, sizeof why) != 0) {
        return refuse(inst, "%s", why);
    }
    if (!inst->initialized) {
        exit_initialization(inst);
    }
    inst->outputs_valid = 0;
    if (inst->delayed_inputs) {
        return delayed_step(inst, currentCommunicationPoint, samples);
    }
    rg_stream_advance(&inst->stream, samples);
    inst->steps_done++;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return refuse(c, "%s", "fmi2DoStep never runs asynchronously, so there is nothing to cancel");
}

static fmi2Status no_status(fmi2Component c, fmi2StatusKind s)
{
    (void)s;
    return refuse(c, "%s", "fmi2DoStep never returns fmi2Pending, so there is no status to query");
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
