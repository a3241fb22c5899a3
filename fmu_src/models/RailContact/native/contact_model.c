/* railgreen native runtime: the RailContact model (see contact_model.h and core/contact_model.py). */
#include "contact_model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define N RG_CONTACTS

static const int CONTRACT_INPUTS[RG_INPUT_COUNT] = RG_CONTRACT_INPUTS;

int rg_model_init(rg_model *m, const rg_kernel *const kernels[])
{
    const rg_kernel *kernel = kernels[0];
    memset(m, 0, sizeof *m);
    m->kernel = kernel;
    rg_support supports[RG_DEFECTS + 1];
    for (int j = 0; j <= RG_DEFECTS; j++) { /* the intact chain, then the defective ones (contact_model.defect_rows) */
        const double *row = RG_DEFECT_TABLE + 7 * j;
        supports[j] = (rg_support){row[1], row[2], row[3], row[4], row[5], row[6]};
        m->defect_x[j] = row[0];
    }
    size_t far_values = 0;
    for (int k = 0; k < RG_KERNEL_COUNT; k++) { /* the rail's stream, then the sleeper quantities' at the sleepers */
        if (rg_stream_init(&m->streams[k], kernels[k], RG_SOURCES, k == 0 ? 0 : RG_SLEEPERS,
                           k == 0 ? NULL : RG_SLEEPER_POSITIONS, 1, RG_FAST) != 0) {
            rg_model_free(m);
            return -1;
        }
        m->streams[k].observers_only = k > 0; /* a sleeper quantity's: only its values at the sleepers are read */
        far_values += m->streams[k].far.count;
    }
    if (far_values != (size_t)RG_FAR_VALUES || /* else the configuration's state layout is not this model's */
        rg_contact_init(&m->rail, (rg_contract)RG_CONTRACT_INDEX, N, m->streams, RG_KERNEL_COUNT, RG_DEFECTS,
                        m->defect_x + 1, supports) != 0) {
        rg_model_free(m);
        return -1;
    }
    m->rail.max_switches = RG_MAX_SWITCHES;
    rg_model_reset(m);
    return 0;
}

void rg_model_free(rg_model *m)
{
    rg_contact_free(&m->rail);
    for (int k = 0; k < RG_KERNEL_COUNT; k++) {
        rg_stream_free(&m->streams[k]);
    }
}

/* The model field of a Boolean parameter: cross_coupling, trapezoidal_vehicle or a contact's wheel_profile. */
static int *flag_of(rg_model *m, const rg_variable *var)
{
    if (var->attribute == RG_ATTR_TRAPEZOIDAL_VEHICLE) {
        return &m->trapezoidal_vehicle;
    }
    return var->attribute == RG_ATTR_WHEEL_PROFILE ? &m->wheel_profile[var->index] : &m->cross_coupling;
}

/* The model field of a Real parameter: a shared one or a contact's wheel_phase. */
static double *parameter_of(rg_model *m, const rg_variable *var)
{
    return var->attribute == RG_ATTR_WHEEL_PHASE ? &m->wheel_phase[var->index] : &m->parameters[var->attribute];
}

void rg_model_reset(rg_model *m)
{
    memcpy(m->parameters, RG_PARAMETER_DEFAULTS, sizeof m->parameters); /* those of other contracts too */
    for (int i = 0; i < N; i++) { /* railgreen.contact_model.wheel_profile_defaults: contact 1 only */
        m->wheel_profile[i] = i == 0;
        m->wheel_phase[i] = 0.0;
    }
    for (int vr = 0; vr < RG_N_VARIABLES; vr++) {
        const rg_variable *var = &RG_VARIABLES[vr];
        if (var->kind == RG_BOOLEAN) {
            *flag_of(m, var) = var->start != 0.0;
        } else if (var->causality == RG_PARAMETER) {
            *parameter_of(m, var) = var->start;
        } else if (var->causality == RG_INPUT) {
            m->signals[RG_SIGNAL(var->attribute)][var->index] = var->start;
        }
    }
    memcpy(m->previous_x, m->signals[RG_SIGNAL(RG_ATTR_X)], sizeof m->previous_x);
    m->initialized = m->started = 0;
    m->steps_done = 0;
    m->problem[0] = '\0';
}

/* ---- variables ----------------------------------------------------------------------------------- */
static rg_verdict fixed(const rg_model *m, const char *name, char *why)
{
    if (!m->initialized) {
        return RG_DONE;
    }
    snprintf(why, RG_WHY_SIZE, "%s is a fixed parameter: it can be set only before initialization ends", name);
    return RG_REFUSED;
}

rg_verdict rg_model_set_real(rg_model *m, const rg_variable *var, double value, char *why)
{
    if (var->causality == RG_PARAMETER) {
        if (fixed(m, var->name, why) != RG_DONE) {
            return RG_REFUSED;
        }
        *parameter_of(m, var) = value;
        m->started = 0;
        return RG_DONE;
    }
    if (!(fabs(value) <= var->limit)) {
        char limit[64];
        snprintf(limit, sizeof limit, "is beyond +-%s", rg_format_real(var->limit).text);
        snprintf(m->problem, sizeof m->problem, "%s = %s %s; the last valid value is kept", var->name,
                 rg_format_real(value).text, isfinite(value) ? limit : "is not finite");
        snprintf(why, RG_WHY_SIZE, "%s", m->problem);
        return RG_KEPT;
    }
    m->signals[RG_SIGNAL(var->attribute)][var->index] = value;
    if (!m->initialized) {
        m->started = 0;
    }
    return RG_DONE;
}

rg_verdict rg_model_set_flag(rg_model *m, const rg_variable *var, int value, char *why)
{
    if (fixed(m, var->name, why) != RG_DONE) {
        return RG_REFUSED;
    }
    *flag_of(m, var) = value != 0;
    m->started = 0;
    return RG_DONE;
}

int rg_model_get_flag(const rg_model *m, const rg_variable *var)
{
    return *flag_of((rg_model *)m, var);
}

static rg_verdict start(rg_model *m, char *why);

/* The sleeper quantities' values at the sleepers (railgreen.contact.ContactRail._sleeper_outputs): the kernels' (the
 * intact sleepers see the defects' forces among the others), and a defective sleeper's own chain where it is one. */
static const double *sleeper_values(rg_model *m)
{
    if (m->sleepers_valid) {
        return m->sleeper_values;
    }
    for (int q = 0; q < RG_SLEEPER_STREAMS; q++) {
        double values[RG_SOURCES + RG_SLEEPERS];
        rg_stream_displacements(&m->streams[1 + q], values);
        memcpy(m->sleeper_values + q * RG_SLEEPERS, values + RG_SOURCES, (size_t)RG_SLEEPERS * sizeof(double));
        for (int j = 0; j < RG_DEFECTS; j++) {
            for (int k = 0; k < RG_SLEEPERS; k++) {
                if (RG_SLEEPER_POSITIONS[k] == m->defect_x[1 + j]) {
                    m->sleeper_values[q * RG_SLEEPERS + k] = m->rail.defect_values[q * RG_DEFECTS + j];
                }
            }
        }
    }
    m->sleepers_valid = 1;
    return m->sleeper_values;
}

static double output(rg_model *m, int attribute, int i)
{
    const rg_contact_rail *r = &m->rail;
    switch (attribute) {
    case RG_ATTR_Q_PAD:
    case RG_ATTR_Q_BALLAST:
    case RG_ATTR_Z_SLEEPER: return sleeper_values(m)[(attribute - RG_ATTR_Q_PAD) * RG_SLEEPERS + i];
    case RG_ATTR_F: return r->force[i];
    case RG_ATTR_W: return r->w[i];
    case RG_ATTR_Z: return r->z[i];
    case RG_ATTR_VZ: return r->vz[i];
    case RG_ATTR_S: return r->suspension[i];
    case RG_ATTR_S_APPLY:
    case RG_ATTR_F_APPLY: return r->applied[i];
    default: return r->mean[i]; /* S_mean, F_mean */
    }
}

double rg_model_get_real(rg_model *m, const rg_variable *var)
{
    if (var->causality == RG_PARAMETER) {
        return *parameter_of(m, var);
    }
    if (var->causality == RG_INPUT) {
        return m->signals[RG_SIGNAL(var->attribute)][var->index];
    }
    char why[RG_WHY_SIZE];
    if (!m->started && start(m, why) != RG_DONE) {
        return NAN; /* invalid parameters: exitInitializationMode says why */
    }
    return output(m, var->attribute, var->index);
}

/* ---- life cycle ---------------------------------------------------------------------------------- */
static void current(const rg_model *m, double out[RG_INPUT_COUNT * N])
{
    for (int k = 0; k < RG_INPUT_COUNT; k++) {
        memcpy(out + k * N, m->signals[RG_SIGNAL(CONTRACT_INPUTS[k])], N * sizeof(double));
    }
}

static rg_contact_inputs inputs_of(const rg_model *m)
{
    static const double zeros[N];
    const double *at[RG_SIGNAL_COUNT];
    for (int a = 0; a < RG_SIGNAL_COUNT; a++) {
        at[a] = zeros;
    }
    for (int k = 0; k < RG_INPUT_COUNT; k++) {
        at[RG_SIGNAL(CONTRACT_INPUTS[k])] = m->signals[RG_SIGNAL(CONTRACT_INPUTS[k])];
    }
    rg_contact_inputs in = {at[RG_SIGNAL(RG_ATTR_ZA)], at[RG_SIGNAL(RG_ATTR_VZA)], at[RG_SIGNAL(RG_ATTR_S)],
                            at[RG_SIGNAL(RG_ATTR_Z)],  at[RG_SIGNAL(RG_ATTR_VZ)],  at[RG_SIGNAL(RG_ATTR_X)],
                            at[RG_SIGNAL(RG_ATTR_V)],  at[RG_SIGNAL(RG_ATTR_R_WHEEL)]};
    return in;
}

/* The first wheel_phase outside [0, C) of a wheel profile (railgreen.contact_model._wheel_profiles), or NULL. */
static const char *invalid_phase(const rg_model *m, char *text, size_t size)
{
    double circumference = RG_WHEEL_S[RG_WHEEL_POINTS > 0 ? RG_WHEEL_POINTS - 1 : 0];
    for (int i = 0; RG_WHEEL_POINTS > 0 && i < N; i++) {
        double phase = m->wheel_phase[i];
        if (!(phase >= 0 && phase < circumference)) {
            snprintf(text, size, "wheel_phase[%d]: phase = %s m must be >= 0 and below the wheel circumference %s m "
                     "(the profile's last s)", i + 1, rg_format_real(phase).text, rg_format_real(circumference).text);
            return text;
        }
    }
    return NULL;
}

/* The parameters' problem (the texts of railgreen.contact_model), or NULL. */
static const char *invalid_parameter(const rg_model *m, char *text, size_t size)
{
    static const int names[] = {RG_ATTR_MASS, RG_ATTR_STATIC_LOAD, RG_ATTR_HERTZ_CONSTANT, RG_ATTR_SUSPENSION_STIFFNESS,
                                RG_ATTR_SUSPENSION_DAMPING, RG_ATTR_GRAVITY};
    static const char *labels[] = {"mass", "static_load", "hertz_constant", "suspension_stiffness",
                                   "suspension_damping", "gravity"};
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
        double value = m->parameters[names[k]];
        if (!(isfinite(value) && value >= 0)) {
            snprintf(text, size, "%s must be a finite number >= 0, got %s", labels[k], rg_format_real(value).text);
            return text;
        }
    }
    double amplitude = m->parameters[RG_ATTR_ROUGHNESS_AMPLITUDE], wavelength = m->parameters[RG_ATTR_ROUGHNESS_WAVELENGTH];
    double max_step = m->parameters[RG_ATTR_MAX_STEP];
    if (!(m->parameters[RG_ATTR_HERTZ_CONSTANT] > 0)) {
        snprintf(text, size, "hertz_constant must be > 0, got %s", rg_format_real(m->parameters[RG_ATTR_HERTZ_CONSTANT]).text);
    } else if (!(isfinite(amplitude) && wavelength > 0 && isfinite(wavelength))) {
        snprintf(text, size, "roughness_wavelength must be finite and > 0 and roughness_amplitude finite, got %s and %s",
                 rg_format_real(wavelength).text, rg_format_real(amplitude).text);
    } else if (RG_CONTRACT_INDEX != RG_HERTZ && !(m->parameters[RG_ATTR_MASS] > 0)) {
        snprintf(text, size, "mass must be > 0 for the %s contract (the rail carries the wheel)", RG_CONTRACT_NAME);
    } else if (RG_DEFECTS > 0 && !m->cross_coupling) {
        snprintf(text, size, "defects need cross_coupling: a defective sleeper's force acts on every contact");
    } else if (!(m->kernel->dt <= max_step && max_step <= RG_LONGEST_MAX_STEP)) {
        snprintf(text, size, "max_step must be between the kernel time step %s s and %s s, got %s",
                 rg_format_real(m->kernel->dt).text, rg_format_real(RG_LONGEST_MAX_STEP).text,
                 rg_format_real(max_step).text);
    } else {
        return invalid_phase(m, text, size);
    }
    return text;
}

/* The current parameters into the rail (not started); RG_REFUSED for invalid ones. */
static rg_verdict apply_parameters(rg_model *m, char *why)
{
    char problem[512];
    if (invalid_parameter(m, problem, sizeof problem) != NULL) {
        snprintf(why, RG_WHY_SIZE, "invalid parameters: %s", problem);
        return RG_REFUSED;
    }
    const double *p = m->parameters;
    m->rail.p = (rg_contact_parameters){p[RG_ATTR_MASS], p[RG_ATTR_STATIC_LOAD], p[RG_ATTR_HERTZ_CONSTANT],
                                        p[RG_ATTR_SUSPENSION_STIFFNESS], p[RG_ATTR_SUSPENSION_DAMPING], p[RG_ATTR_GRAVITY]};
    m->rail.roughness = (rg_roughness){{RG_ROUGHNESS_X, RG_ROUGHNESS_R, RG_ROUGHNESS_POINTS},
                                       p[RG_ATTR_ROUGHNESS_AMPLITUDE], p[RG_ATTR_ROUGHNESS_WAVELENGTH]};
    m->rail.wheel = (rg_wheel_profile){{RG_WHEEL_S, RG_WHEEL_R, RG_WHEEL_POINTS}, m->wheel_profile, m->wheel_phase};
    m->streams[0].cross_coupling = m->cross_coupling; /* (the sleeper streams' observers see every source) */
    m->rail.trapezoidal_vehicle = m->trapezoidal_vehicle;
    return RG_DONE;
}

static rg_verdict start(rg_model *m, char *why)
{
    if (apply_parameters(m, why) != RG_DONE) {
        return RG_REFUSED;
    }
    rg_contact_inputs in = inputs_of(m);
    rg_contact_start(&m->rail, &in);
    current(m, m->started_with);
    m->started = 1;
    m->sleepers_valid = 0;
    return RG_DONE;
}

/* ---- start values that contradict the parameters (railgreen.contact_model._start_warning) ------------ */
#define NOT_THE_DATUM                                                                                              \
    " at the start is not the equilibrium datum 0 (displacements are from the static equilibrium of the start): "

/* off as a percentage of of (inf where of is 0). */
static double percent(double off, double of)
{
    return of != 0.0 ? 100 * off / of : INFINITY;
}

/* Contact i's start value that contradicts the parameters into text[size]; 0 if none. */
static int contradiction(const rg_model *m, int i, char *text, size_t size)
{
    const double *p = m->parameters;
    double s0 = p[RG_ATTR_STATIC_LOAD];
    if (RG_CONTRACT_INDEX == RG_WHEEL) {
        double s = m->signals[RG_SIGNAL(RG_ATTR_S)][i];
        if (!(fabs(s - s0) > RG_START_TOLERANCE * s0)) {
            return 0;
        }
        snprintf(text, size, "S[%d] = %s N at the start differs from static_load = %s N by %.3g per cent; the FMU "
                 "starts in static equilibrium under the S[%d] sent (contact force S[%d] + m g = %.6g N; the wheel "
                 "contract does not use static_load)", i + 1, rg_format_real(s).text, rg_format_real(s0).text,
                 percent(fabs(s - s0), s0), i + 1, i + 1, s + p[RG_ATTR_MASS] * p[RG_ATTR_GRAVITY]);
    } else if (RG_CONTRACT_INDEX == RG_SUSPENSION) {
        double za = m->signals[RG_SIGNAL(RG_ATTR_ZA)][i], spring = p[RG_ATTR_SUSPENSION_STIFFNESS] * za;
        if (!(fabs(spring) > RG_START_TOLERANCE * s0)) {
            return 0;
        }
        snprintf(text, size, "za[%d] = %s m" NOT_THE_DATUM "the suspension force S0 + k za would be %.6g N, %.3g per "
                 "cent off static_load = %s N; the FMU takes the start as the equilibrium (z[%d] starts at za[%d], "
                 "S[%d] at static_load)", i + 1, rg_format_real(za).text, s0 + spring, percent(fabs(spring), s0),
                 rg_format_real(s0).text, i + 1, i + 1, i + 1);
    } else {
        double z = m->signals[RG_SIGNAL(RG_ATTR_Z)][i], hertz = p[RG_ATTR_HERTZ_CONSTANT];
        double f0 = s0 + p[RG_ATTR_MASS] * p[RG_ATTR_GRAVITY];
        double pressed = hertz * pow(fmax(pow(f0 / hertz, 2.0 / 3.0) + z, 0.0), 1.5);
        if (!(fabs(pressed - f0) > RG_START_TOLERANCE * f0)) {
            return 0;
        }
        snprintf(text, size, "z[%d] = %s m" NOT_THE_DATUM "a wheel there would press the rail with %.6g N, %.3g per "
                 "cent off the static contact force static_load + m g = %.6g N; the FMU takes the start as the "
                 "equilibrium (F[%d] starts at %.6g N)", i + 1, rg_format_real(z).text, pressed,
                 percent(fabs(pressed - f0), f0), f0, i + 1, f0);
    }
    return 1;
}

/* RG_WARNED with the warning in why if start values contradict the parameters (the first contact so affected, and
 * how many others), else RG_DONE. */
/* A defective sleeper the start loads by more than RG_START_TOLERANCE of the static contact force into text[size]
 * (railgreen.contact_model._defect_contradiction); 0 if none. */
static int defect_contradiction(const rg_model *m, char *text, size_t size)
{
    int worst = -1;
    double largest = 0.0;
    for (int j = 0; j < m->rail.n_defects; j++) {
        double mismatch = rg_defect_start_mismatch(&m->rail, j);
        if (worst < 0 || fabs(mismatch) > fabs(largest)) {
            worst = j;
            largest = mismatch;
        }
    }
    const double *p = m->parameters;
    double stat = p[RG_ATTR_STATIC_LOAD] + p[RG_ATTR_MASS] * p[RG_ATTR_GRAVITY];
    if (worst < 0 || !(fabs(largest) > RG_START_TOLERANCE * stat)) {
        return 0;
    }
    snprintf(text, size, "the defective sleeper at %s m is loaded at the start: its support carries %.6g N %s than an "
             "intact one would under the start's rail, which the start leaves out (not in equilibrium: a transient "
             "follows); start the contacts beyond the influence range (%s m) of every defect",
             rg_format_real(m->rail.defect_x[worst]).text, fabs(largest), largest > 0 ? "less" : "more",
             rg_format_real(m->kernel->influence_range).text);
    return 1;
}

static rg_verdict start_warning(const rg_model *m, char *why)
{
    char first[RG_WHY_SIZE / 2], clause[RG_WHY_SIZE / 2], defect[RG_WHY_SIZE / 2];
    int found = 0, loaded = defect_contradiction(m, defect, sizeof defect);
    for (int i = 0; i < N; i++) {
        found += contradiction(m, i, found ? clause : first, sizeof first);
    }
    if (found == 0 && !loaded) {
        return RG_DONE;
    }
    char others[64] = "";
    if (found > 1) {
        snprintf(others, sizeof others, " (and at %d more contact(s))", found - 1);
    }
    char text[2 * RG_WHY_SIZE];
    if (found == 0) {
        snprintf(text, sizeof text, "%s", defect);
    } else {
        snprintf(text, sizeof text, "start values contradict the parameters: %s%s%s%s", first, others,
                 loaded ? "; " : "", loaded ? defect : "");
    }
    snprintf(why, RG_WHY_SIZE, "%.*s", RG_WHY_SIZE - 1, text);
    return RG_WARNED;
}

rg_verdict rg_model_exit_initialization(rg_model *m, char *why)
{
    if (start(m, why) != RG_DONE) {
        return RG_REFUSED;
    }
    m->initialized = 1;
    return start_warning(m, why);
}

/* The step's refusal for its length (max_step, then the 2^31 samples a step may have), or RG_DONE. */
static rg_verdict too_long(const rg_model *m, double step_size, double samples, char *why)
{
    double max_step = m->parameters[RG_ATTR_MAX_STEP];
    if (step_size > max_step) {
        snprintf(why, RG_WHY_SIZE, "communication step %s s refused: it is longer than max_step = %s s, the longest "
                 "step this FMU takes in one call (it solves the contacts at every kernel time step, %s s); set the "
                 "parameter max_step (up to %s s) before initialization ends to take longer steps",
                 rg_format_real(step_size).text, rg_format_real(max_step).text, rg_format_real(m->kernel->dt).text,
                 rg_format_real(RG_LONGEST_MAX_STEP).text);
        return RG_REFUSED;
    }
    if (samples > 2147483648.0) {
        snprintf(why, RG_WHY_SIZE, "communication step %s s refused: this model sub-steps every kernel time step and "
                 "takes at most 2^31 of them per step", rg_format_real(step_size).text);
        return RG_REFUSED;
    }
    return RG_DONE;
}

rg_verdict rg_model_step(rg_model *m, double current_time, double step_size, char *why)
{
    double samples;
    if (rg_samples_of_step(m->problem, current_time, step_size, m->kernel->dt, &samples, why, RG_WHY_SIZE) != 0 ||
        too_long(m, step_size, samples, why) != RG_DONE) {
        return RG_REFUSED;
    }
    rg_verdict done = m->initialized ? RG_DONE : rg_model_exit_initialization(m, why);
    if (done == RG_REFUSED) {
        return RG_REFUSED;
    }
    double now[RG_INPUT_COUNT * N];
    current(m, now);
    if (m->steps_done == 0 && memcmp(now, m->started_with, sizeof now) != 0) {
        if (start(m, why) != RG_DONE) { /* the master passed its values after initialization: start from those */
            return RG_REFUSED;
        }
        done = start_warning(m, why);
    }
    double speeds[N];
    const double *x = m->signals[RG_SIGNAL(RG_ATTR_X)], *v = m->signals[RG_SIGNAL(RG_ATTR_V)];
    for (int i = 0; i < N; i++) {
        speeds[i] = rg_contact_speed(v[i], x[i], m->previous_x[i], m->rail.span);
    }
    rg_contact_inputs in = inputs_of(m);
    in.v = speeds;
    rg_contact_step(&m->rail, &in, (int64_t)samples);
    m->sleepers_valid = 0;
    memcpy(m->previous_x, x, sizeof m->previous_x);
    m->steps_done++;
    return done;
}

/* ---- state bytes: the Python runtime's layout (contact_state.h) ------------------------------------ */
#define RAIL_ARRAYS RG_CONTACT_RAIL_ARRAYS

/* The per-contact arrays of the rail's state in the state's order (railgreen.contact: Unsprung, Exchange, rest). */
static void rail_arrays(rg_contact_rail *r, double *arrays[RAIL_ARRAYS])
{
    double *at[RAIL_ARRAYS] = {r->z,    r->vz,   r->az,   r->force,      r->suspension, r->mean,   r->previous_mean,
                               r->applied, r->given, r->debt, r->proxy_load, r->before, r->effective, r->offset,
                               r->w, r->origin};
    memcpy(arrays, at, sizeof at);
}

size_t rg_model_state_size(const rg_model *m)
{
    return rg_contact_state_size(N, RG_INPUT_COUNT, RG_PARAMETER_COUNT, m->kernel->n_lags, RG_FAR_VALUES, RG_DEFECTS);
}

static void put(unsigned char *bytes, size_t *at, const void *value, size_t size)
{
    memcpy(bytes + *at, value, size);
    *at += size;
}

static void take(const unsigned char *bytes, size_t *at, void *value, size_t size)
{
    memcpy(value, bytes + *at, size);
    *at += size;
}

/* The contacts' wheel_phase, then wheel_profile as 0 or 1 (float64, as every value of the state). */
static void put_wheel_parameters(const rg_model *m, unsigned char *bytes, size_t *at)
{
    double carried[N];
    for (int i = 0; i < N; i++) {
        carried[i] = m->wheel_profile[i] ? 1.0 : 0.0;
    }
    put(bytes, at, m->wheel_phase, sizeof m->wheel_phase);
    put(bytes, at, carried, sizeof carried);
}

static void take_wheel_parameters(rg_model *m, const unsigned char *bytes, size_t *at)
{
    double carried[N];
    take(bytes, at, m->wheel_phase, sizeof m->wheel_phase);
    take(bytes, at, carried, sizeof carried);
    for (int i = 0; i < N; i++) {
        m->wheel_profile[i] = carried[i] != 0.0;
    }
}

/* The defects' forces, the defective sleepers' values, then the chains' states (intact ones first). */
static void put_defects(const rg_contact_rail *r, unsigned char *bytes, size_t *at)
{
    int d = r->n_defects;
    put(bytes, at, r->defect_force, (size_t)d * sizeof(double));
    put(bytes, at, r->defect_values, 3 * (size_t)d * sizeof(double));
    for (int j = 0; j < d; j++) {
        put(bytes, at, r->intact[j].state, sizeof r->intact[j].state);
    }
    for (int j = 0; j < d; j++) {
        put(bytes, at, r->defective[j].state, sizeof r->defective[j].state);
    }
}

static void take_defects(rg_contact_rail *r, const unsigned char *bytes, size_t *at)
{
    int d = r->n_defects;
    take(bytes, at, r->defect_force, (size_t)d * sizeof(double));
    take(bytes, at, r->defect_values, 3 * (size_t)d * sizeof(double));
    for (int j = 0; j < d; j++) {
        take(bytes, at, r->intact[j].state, sizeof r->intact[j].state);
    }
    for (int j = 0; j < d; j++) {
        take(bytes, at, r->defective[j].state, sizeof r->defective[j].state);
    }
}

#define RINGS 4 /* the rail stream's force, position, inputs, anchor: every stream's (ContactRailModel._values) */
#define STREAM_ARRAYS (RINGS + RG_KERNEL_COUNT)

/* The streams' arrays in the state's order (the rail stream's rings, then every stream's far field), and their sizes
 * in bytes. */
static void stream_arrays(rg_model *m, double *arrays[STREAM_ARRAYS], size_t sizes[STREAM_ARRAYS])
{
    rg_stream *s = &m->streams[0];
    size_t ring = sizeof(double) * RG_SOURCES * (size_t)m->kernel->n_lags;
    double *at[RINGS] = {s->force, s->position, s->inputs, s->anchor};
    size_t bytes[RINGS] = {ring, ring, 2 * RG_SOURCES * sizeof(double), 2 * RG_SOURCES * sizeof(double)};
    memcpy(arrays, at, sizeof at);
    memcpy(sizes, bytes, sizeof bytes);
    for (int k = 0; k < RG_KERNEL_COUNT; k++) {
        arrays[RINGS + k] = m->streams[k].far.values;
        sizes[RINGS + k] = m->streams[k].far.count * sizeof(double);
    }
}

/* Every sleeper stream's rings are the rail stream's (the same sources); all continue at the saved counters. */
static void resume_streams(rg_model *m, int64_t head, int64_t interval)
{
    for (int k = RG_KERNEL_COUNT - 1; k >= 0; k--) { /* the sleeper streams' history is the rail's */
        rg_stream_resume_as(&m->streams[k], &m->streams[0], head, interval);
    }
}

void rg_model_save(rg_model *m, unsigned char *bytes)
{
    char why[RG_WHY_SIZE];
    if (!m->initialized) {
        rg_model_exit_initialization(m, why);
    }
    uint32_t words[4] = {RG_CONTACT_STATE_VERSION, (uint32_t)RG_CONTRACT_INDEX, (uint32_t)N, (uint32_t)m->kernel->n_lags};
    int64_t counters[3] = {m->streams[0].head, m->streams[0].interval, m->steps_done};
    int32_t flags = (m->cross_coupling ? 1 : 0) | (m->trapezoidal_vehicle ? 2 : 0);
    double now[RG_INPUT_COUNT * N], *arrays[RAIL_ARRAYS], *stream[STREAM_ARRAYS];
    double span_time[2] = {m->rail.span, m->rail.time};
    size_t at = 0, sizes[STREAM_ARRAYS];
    put(bytes, &at, RG_CONTACT_STATE_MAGIC, 8);
    put(bytes, &at, words, sizeof words);
    put(bytes, &at, counters, sizeof counters);
    put(bytes, &at, &flags, sizeof flags);
    put(bytes, &at, m->kernel->hash, RG_CONTACT_HASH_LENGTH);
    current(m, now);
    put(bytes, &at, m->parameters, sizeof m->parameters);
    put_wheel_parameters(m, bytes, &at);
    put(bytes, &at, now, sizeof now);
    put(bytes, &at, m->started_with, sizeof m->started_with);
    put(bytes, &at, m->previous_x, sizeof m->previous_x);
    rail_arrays(&m->rail, arrays);
    for (int a = 0; a < RAIL_ARRAYS; a++) {
        put(bytes, &at, arrays[a], N * sizeof(double));
    }
    put(bytes, &at, span_time, sizeof span_time);
    put_defects(&m->rail, bytes, &at);
    stream_arrays(m, stream, sizes);
    for (int a = 0; a < STREAM_ARRAYS; a++) {
        if (sizes[a] > 0) {
            put(bytes, &at, stream[a], sizes[a]);
        }
    }
}

rg_verdict rg_model_check_state(const rg_model *m, const unsigned char *bytes, size_t size, char *why)
{
    int bad = rg_contact_state_check(bytes, size, RG_CONTRACT_INDEX, N, RG_INPUT_COUNT, RG_PARAMETER_COUNT,
                                     m->kernel->n_lags, RG_FAR_VALUES, RG_DEFECTS, m->kernel->hash, why, RG_WHY_SIZE);
    return bad ? RG_REFUSED : RG_DONE;
}

rg_verdict rg_model_restore(rg_model *m, const unsigned char *bytes, size_t size, char *why)
{
    if (!m->initialized && rg_model_exit_initialization(m, why) == RG_REFUSED) { /* a start warning: replaced below */
        return RG_REFUSED;
    }
    if (rg_model_check_state(m, bytes, size, why) != RG_DONE) {
        return RG_REFUSED;
    }
    int64_t counters[3];
    int32_t flags;
    double now[RG_INPUT_COUNT * N], started_with[RG_INPUT_COUNT * N], previous_x[N], *arrays[RAIL_ARRAYS];
    double span_time[2], *stream[STREAM_ARRAYS];
    size_t at = 8 + 4 * sizeof(uint32_t), sizes[STREAM_ARRAYS];
    take(bytes, &at, counters, sizeof counters);
    take(bytes, &at, &flags, sizeof flags);
    at += RG_CONTACT_HASH_LENGTH;
    take(bytes, &at, m->parameters, sizeof m->parameters);
    take_wheel_parameters(m, bytes, &at);
    take(bytes, &at, now, sizeof now);
    take(bytes, &at, started_with, sizeof started_with);
    take(bytes, &at, previous_x, sizeof previous_x);
    for (int k = 0; k < RG_INPUT_COUNT; k++) {
        memcpy(m->signals[RG_SIGNAL(CONTRACT_INPUTS[k])], now + k * N, N * sizeof(double));
    }
    m->cross_coupling = (flags & 1) != 0;
    m->trapezoidal_vehicle = (flags & 2) != 0;
    if (apply_parameters(m, why) != RG_DONE) { /* the restored parameters; the state is the saved one, no start */
        return RG_REFUSED;
    }
    memcpy(m->started_with, started_with, sizeof started_with);
    memcpy(m->previous_x, previous_x, sizeof previous_x);
    rail_arrays(&m->rail, arrays);
    for (int a = 0; a < RAIL_ARRAYS; a++) {
        take(bytes, &at, arrays[a], N * sizeof(double));
    }
    take(bytes, &at, span_time, sizeof span_time);
    m->rail.span = span_time[0];
    m->rail.time = span_time[1];
    take_defects(&m->rail, bytes, &at);
    stream_arrays(m, stream, sizes);
    for (int a = 0; a < STREAM_ARRAYS; a++) {
        if (sizes[a] > 0) {
            take(bytes, &at, stream[a], sizes[a]);
        }
    }
    resume_streams(m, counters[0], counters[1]);
    m->sleepers_valid = 0;
    m->steps_done = counters[2];
    m->problem[0] = '\0';
    return RG_DONE;
}

rg_verdict rg_model_set_derivative(rg_model *m, const rg_variable *var, int order, double value, char *why)
{
    (void)m, (void)order, (void)value;
    snprintf(why, RG_WHY_SIZE, "the derivative of %s is refused: %s", var->name, RG_NO_INPUT_DERIVATIVES);
    return RG_REFUSED;
}
