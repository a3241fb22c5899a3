/* railgreen native runtime: the RailTrack model (see rail_model.h and core/railtrack.py). */
#include "rail_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rail_state.h"

#define N RG_CONTACTS
#define N_OBS RG_OBSERVERS
#define N_STREAMS (1 + RG_QUANTITY_STREAMS)

/* Stream i of the model: 0 the rail's, 1 .. RG_SLEEPER_STREAMS the sleeper quantities', then the observer
 * quantities' (all fed the same inputs). */
static rg_stream *stream_of(rg_model *m, int i)
{
    return i == 0 ? &m->stream : &m->quantity_streams[i - 1];
}

/* Whether stream i reads at the observers (the rail's and the observer quantities') rather than at the sleepers. */
static int observes(int i)
{
    return i == 0 || i > RG_SLEEPER_STREAMS;
}

/* The stream of output index, and the first output of that stream (RailTrackModel._output_groups). */
static int output_stream(int index, int *first)
{
    int i = 0, start = 0, next = N + N_OBS;
    while (index >= next) {
        i++;
        start = next;
        next += observes(i) ? N_OBS : RG_SLEEPERS;
    }
    *first = start;
    return i;
}

/* The outputs and coupling terms belong to another state: evaluate them again when read. */
static void invalidate(rg_model *m)
{
    memset(m->valid, 0, sizeof m->valid);
    m->coupling_valid = 0;
}

int rg_model_init(rg_model *m, const rg_kernel *const kernels[])
{
    memset(m, 0, sizeof *m);
    m->kernel = kernels[0];
    size_t far_values = 0;
    for (int i = 0; i < N_STREAMS; i++) {
        if (rg_stream_init(stream_of(m, i), kernels[i], N, observes(i) ? N_OBS : RG_SLEEPERS,
                           observes(i) ? RG_OBSERVER_POSITIONS : RG_SLEEPER_POSITIONS, 1, RG_FAST) != 0) {
            rg_model_free(m);
            return -1;
        }
        stream_of(m, i)->observers_only = i > 0; /* a quantity's: only its observers' values are outputs */
        far_values += stream_of(m, i)->far.count;
    }
    if (far_values != (size_t)RG_FAR_VALUES) { /* the configuration's state layout is not this model's */
        rg_model_free(m);
        return -1;
    }
    rg_model_reset(m);
    return 0;
}

void rg_model_free(rg_model *m)
{
    for (int i = 0; i < N_STREAMS; i++) {
        rg_stream_free(stream_of(m, i));
    }
}

/* New inputs (the current F, x) to every stream. */
static void set_stream_inputs(rg_model *m)
{
    for (int i = 0; i < N_STREAMS; i++) {
        rg_stream_set_inputs(stream_of(m, i), m->F, m->x);
    }
}

static double *real_field(rg_model *m, int attribute, int index)
{
    switch (attribute) {
    case RG_ATTR_X_OBS: return &m->x_obs[index];
    case RG_ATTR_F: return &m->F[index];
    case RG_ATTR_X: return &m->x[index];
    case RG_ATTR_V: return &m->v[index];
    default: return NULL;
    }
}

/* No input derivative given for the coming step (F, v held; x moves at v). */
static void clear_derivatives(rg_model *m)
{
    memset(m->derivatives, 0, sizeof m->derivatives);
    memset(m->given, 0, sizeof m->given);
}

void rg_model_reset(rg_model *m)
{
    for (int vr = 0; vr < RG_N_VARIABLES; vr++) {
        const rg_variable *var = &RG_VARIABLES[vr];
        if (var->kind == RG_BOOLEAN) {
            m->flags[var->attribute] = var->start != 0.0;
        } else if (var->causality != RG_OUTPUT) {
            *real_field(m, var->attribute, var->index) = var->start;
        }
    }
    m->initialized = 0;
    invalidate(m);
    m->steps_done = 0;
    m->problem[0] = '\0';
    memset(m->started_with, 0, sizeof m->started_with);
    memcpy(m->previous_x, m->x, sizeof m->x);
    m->previous_step = 0.0;
    clear_derivatives(m);
}

static void current(const rg_model *m, double out[3 * N])
{
    memcpy(out, m->F, sizeof m->F);
    memcpy(out + N, m->x, sizeof m->x);
    memcpy(out + 2 * N, m->v, sizeof m->v);
}

/* The observers' streams read at x_obs. */
static void place_observers(rg_model *m)
{
    for (int i = 0; i < N_STREAMS; i++) {
        if (observes(i)) {
            memcpy(stream_of(m, i)->observers, m->x_obs, (size_t)N_OBS * sizeof(double));
        }
    }
}

static void start_stream(rg_model *m)
{
    place_observers(m);
    for (int i = 0; i < N_STREAMS; i++) {
        rg_stream *s = stream_of(m, i);
        s->cross_coupling = m->flags[RG_ATTR_CROSS_COUPLING];
        rg_stream_start(s, m->F, m->x, m->flags[RG_ATTR_START_STATIC], m->flags[RG_ATTR_DELAYED_INPUTS] ? m->v : NULL);
    }
    current(m, m->started_with);
    invalidate(m);
}

rg_verdict rg_model_exit_initialization(rg_model *m, char *why)
{
    (void)why;
    start_stream(m);
    m->initialized = 1;
    return RG_DONE;
}

/* In initialization mode the outputs show the start under the current values. */
static void ensure_started(rg_model *m)
{
    if (!m->initialized) {
        start_stream(m);
    }
}

static rg_verdict refused(char *why, const char *name)
{
    snprintf(why, RG_WHY_SIZE, "%s is a fixed parameter: it can be set only before initialization ends", name);
    return RG_REFUSED;
}

rg_verdict rg_model_set_real(rg_model *m, const rg_variable *var, double value, char *why)
{
    if (var->attribute == RG_ATTR_X_OBS && m->initialized) {
        return refused(why, var->name);
    }
    if (!(fabs(value) <= var->limit)) {
        char limit[64];
        snprintf(limit, sizeof limit, "is beyond +-%s", rg_format_real(var->limit).text);
        snprintf(m->problem, sizeof m->problem, "%s = %s %s; the last valid value is kept", var->name,
                 rg_format_real(value).text, isfinite(value) ? limit : "is not finite");
        snprintf(why, RG_WHY_SIZE, "%s", m->problem);
        return RG_KEPT;
    }
    *real_field(m, var->attribute, var->index) = value;
    invalidate(m);
    if (m->initialized && (var->attribute == RG_ATTR_F || var->attribute == RG_ATTR_X)) {
        set_stream_inputs(m);
    }
    return RG_DONE;
}

/* The row of an input's values in current() order (F, x, v: 0, 1, 2), -1 for any other variable. */
static int input_row(int attribute)
{
    switch (attribute) {
    case RG_ATTR_F: return 0;
    case RG_ATTR_X: return 1;
    case RG_ATTR_V: return 2;
    default: return -1;
    }
}

rg_verdict rg_model_set_derivative(rg_model *m, const rg_variable *var, int order, double value, char *why)
{
    int row = var->kind == RG_REAL ? input_row(var->attribute) : -1;
    if (row < 0) {
        snprintf(why, RG_WHY_SIZE, "the derivative of %s is refused: input derivatives are taken for the inputs F, x "
                 "and v only", var->name);
        return RG_REFUSED;
    }
    if (order != 1) {
        snprintf(why, RG_WHY_SIZE, "the derivative of %s of order %d is refused: this FMU takes first derivatives "
                 "(order 1) only", var->name, order);
        return RG_REFUSED;
    }
    if (m->flags[RG_ATTR_DELAYED_INPUTS]) {
        snprintf(why, RG_WHY_SIZE, "the derivative of %s is refused: with delayed_inputs the inputs are a wheel's "
                 "values of each point, they are not extrapolated", var->name);
        return RG_REFUSED;
    }
    if (!isfinite(value)) {
        snprintf(m->problem, sizeof m->problem, "d%s/dt = %s is not finite; the last valid value is kept", var->name,
                 rg_format_real(value).text);
        snprintf(why, RG_WHY_SIZE, "%s", m->problem);
        return RG_KEPT;
    }
    m->derivatives[row * N + var->index] = value;
    m->given[row * N + var->index] = 1.0;
    return RG_DONE;
}

rg_verdict rg_model_set_flag(rg_model *m, const rg_variable *var, int value, char *why)
{
    if (m->initialized) {
        return refused(why, var->name);
    }
    m->flags[var->attribute] = value != 0;
    invalidate(m);
    return RG_DONE;
}

int rg_model_get_flag(const rg_model *m, const rg_variable *var)
{
    return m->flags[var->attribute];
}

/* A stream's values at its receivers (the contacts, then its observers) into out: now, or in the delayed mode after
 * the first step at the time of the delayed inputs. */
static void stream_values(const rg_model *m, rg_stream *s, double *out)
{
    if (m->flags[RG_ATTR_DELAYED_INPUTS] && m->steps_done) {
        rg_stream_previous_displacements(s, out);
    } else {
        rg_stream_displacements(s, out);
    }
}

/* Output index, evaluating only its stream (once per state): a quantity stream's values at its observers (the
 * sleepers or the observers) follow its values at the contacts, which are not outputs. */
static double output(rg_model *m, int index)
{
    ensure_started(m);
    int first, i = output_stream(index, &first);
    if (!m->valid[i]) {
        if (i == 0) {
            stream_values(m, &m->stream, m->outputs);
        } else {
            double values[N + (N_OBS > RG_SLEEPERS ? N_OBS : RG_SLEEPERS)];
            stream_values(m, stream_of(m, i), values);
            memcpy(m->outputs + first, values + N, (size_t)stream_of(m, i)->n_obs * sizeof(double));
        }
        m->valid[i] = 1;
    }
    return m->outputs[index];
}

static const double *coupling(rg_model *m)
{
    ensure_started(m);
    if (!m->coupling_valid) {
        int delayed = m->flags[RG_ATTR_DELAYED_INPUTS];
        int64_t known = delayed && m->steps_done ? 1 : 0;
        double predicted[N], c0[N], c1[N];
        rg_stream_predicted(&m->stream, known, delayed ? m->v : NULL, predicted);
        rg_stream_compliances(&m->stream, known, delayed ? m->v : NULL, c0, c1);
        for (int i = 0; i < N; i++) {
            m->coupling[3 * i] = predicted[i];
            m->coupling[3 * i + 1] = c0[i];
            m->coupling[3 * i + 2] = c1[i];
        }
        m->coupling_valid = 1;
    }
    return m->coupling;
}

double rg_model_get_real(rg_model *m, const rg_variable *var)
{
    switch (var->attribute) {
    case RG_ATTR_W: return output(m, var->index);
    case RG_ATTR_COUPLING: return coupling(m)[var->index];
    default: return *real_field(m, var->attribute, var->index);
    }
}

/* F, x, v at the end of a step of step_size s into ahead[3n] (current() order): each held, or moved by its given
 * derivative times the step; x without a derivative moves at the contact's speed (rg_contact_speed). -1 (why says
 * which) if one is not finite or beyond its limit. */
static int extrapolated(const rg_model *m, double current_time, double step_size, double ahead[3 * N], char *why)
{
    static const char *const names[3] = {"F", "x", "v"};
    static const int attributes[3] = {RG_ATTR_F, RG_ATTR_X, RG_ATTR_V};
    double now[3 * N];
    current(m, now);
    for (int row = 0; row < 3; row++) {
        double limit = 0.0;
        for (int vr = 0; vr < RG_N_VARIABLES; vr++) {
            if (RG_VARIABLES[vr].kind == RG_REAL && RG_VARIABLES[vr].attribute == attributes[row]) {
                limit = RG_VARIABLES[vr].limit;
            }
        }
        for (int i = 0; i < N; i++) {
            int at = row * N + i;
            double speed = rg_contact_speed(m->v[i], m->x[i], m->previous_x[i], m->previous_step);
            double rate = m->given[at] == 1.0 ? m->derivatives[at] : (row == 1 ? speed : 0.0);
            ahead[at] = rate != 0.0 ? now[at] + rate * step_size : now[at];
            if (!(fabs(ahead[at]) <= limit)) {
                char beyond[64];
                snprintf(beyond, sizeof beyond, "is beyond +-%s", rg_format_real(limit).text);
                snprintf(why, RG_WHY_SIZE, "step at t = %s refused: extrapolated over the step, %s[%d] = %s %s",
                         rg_format_real(current_time).text, names[row], i + 1, rg_format_real(ahead[at]).text,
                         isfinite(ahead[at]) ? beyond : "is not finite");
                return -1;
            }
        }
    }
    return 0;
}

rg_verdict rg_model_step(rg_model *m, double current_time, double step_size, char *why)
{
    double samples;
    if (rg_samples_of_step(m->problem, current_time, step_size, m->kernel->dt, &samples, why, RG_WHY_SIZE) != 0) {
        return RG_REFUSED;
    }
    int delayed = m->flags[RG_ATTR_DELAYED_INPUTS];
    double ahead[3 * N];
    if (!delayed && extrapolated(m, current_time, step_size, ahead, why) != 0) {
        return RG_REFUSED;
    }
    if (!m->initialized) {
        rg_model_exit_initialization(m, why);
    }
    if (delayed) {
        if (samples != 1) {
            snprintf(why, RG_WHY_SIZE, "step at t = %s refused: with delayed_inputs the communication step must be "
                     "exactly the kernel time step %s s", rg_format_real(current_time).text,
                     rg_format_real(m->kernel->dt).text);
            return RG_REFUSED;
        }
        double now[3 * N];
        current(m, now);
        if (m->steps_done == 0 && memcmp(now, m->started_with, sizeof now) != 0) {
            start_stream(m); /* the master set the inputs after initialization: start from those */
        }
        set_stream_inputs(m);
    }
    for (int i = 0; i < N_STREAMS; i++) {
        rg_stream_advance(stream_of(m, i), samples);
    }
    memcpy(m->previous_x, m->x, sizeof m->x);
    m->previous_step = step_size;
    if (!delayed) { /* the inputs at the end of the step: the samples of the step ramp to them */
        memcpy(m->F, ahead, sizeof m->F);
        memcpy(m->x, ahead + N, sizeof m->x);
        memcpy(m->v, ahead + 2 * N, sizeof m->v);
        set_stream_inputs(m);
    }
    clear_derivatives(m);
    m->steps_done++;
    invalidate(m);
    return RG_DONE;
}

/* ---- state bytes (rail_state.h) ----------------------------------------------------------------- */
size_t rg_model_state_size(const rg_model *m)
{
    return rg_state_size(N, N_OBS, m->kernel->n_lags, RG_FAR_VALUES);
}

#define RAIL_FIELDS 13 /* the fields before the far fields */
#define STATE_FIELDS (RAIL_FIELDS + N_STREAMS)

/* The float64 fields of the state after its header, in order (rail_state.h): addresses and sizes; the far fields of
 * the streams last (none with the exact method). */
static void state_fields(rg_model *m, double *fields[STATE_FIELDS], size_t sizes[STATE_FIELDS])
{
    rg_stream *s = &m->stream;
    size_t ring = (size_t)N * (size_t)m->kernel->n_lags * sizeof(double);
    double *at[RAIL_FIELDS] = {s->force, s->position, s->inputs, s->anchor, m->F, m->x, m->v, m->x_obs,
                               m->started_with, m->previous_x, &m->previous_step, m->derivatives, m->given};
    size_t bytes[RAIL_FIELDS] = {ring, ring, 2 * N * sizeof(double), 2 * N * sizeof(double), sizeof m->F, sizeof m->x,
                                 sizeof m->v, N_OBS * sizeof(double), sizeof m->started_with, sizeof m->previous_x,
                                 sizeof m->previous_step, sizeof m->derivatives, sizeof m->given};
    memcpy(fields, at, sizeof at);
    memcpy(sizes, bytes, sizeof bytes);
    for (int i = 0; i < N_STREAMS; i++) {
        fields[RAIL_FIELDS + i] = stream_of(m, i)->far.values;
        sizes[RAIL_FIELDS + i] = stream_of(m, i)->far.count * sizeof(double);
    }
}

void rg_model_save(rg_model *m, unsigned char *bytes)
{
    char why[RG_WHY_SIZE];
    if (!m->initialized) {
        rg_model_exit_initialization(m, why);
    }
    const rg_stream *s = &m->stream;
    rg_state_header h = {.version = RG_STATE_VERSION, .contacts = N, .observers = N_OBS, .fast = RG_FAST,
                         .n_lags = m->kernel->n_lags, .head = s->head, .interval = s->interval,
                         .steps_done = m->steps_done, .start_static = m->flags[RG_ATTR_START_STATIC],
                         .cross_coupling = m->flags[RG_ATTR_CROSS_COUPLING],
                         .delayed_inputs = m->flags[RG_ATTR_DELAYED_INPUTS], .sleepers = RG_SLEEPERS};
    memcpy(h.magic, RG_STATE_MAGIC, 8);
    memcpy(h.kernel, m->kernel->hash, RG_STATE_HASH_LENGTH);
    memcpy(bytes, &h, sizeof h);
    double *fields[STATE_FIELDS];
    size_t sizes[STATE_FIELDS], at = sizeof h;
    state_fields(m, fields, sizes);
    for (int f = 0; f < STATE_FIELDS; at += sizes[f++]) {
        if (sizes[f] > 0) { /* the far field of the exact method: none */
            memcpy(bytes + at, fields[f], sizes[f]);
        }
    }
}

rg_verdict rg_model_check_state(const rg_model *m, const unsigned char *bytes, size_t size, char *why)
{
    int bad = rg_state_check(bytes, size, N, N_OBS, RG_SLEEPERS, m->kernel->n_lags, RG_FAR_VALUES, m->kernel->hash,
                             why, RG_WHY_SIZE);
    return bad ? RG_REFUSED : RG_DONE;
}

rg_verdict rg_model_restore(rg_model *m, const unsigned char *bytes, size_t size, char *why)
{
    if (!m->initialized) {
        rg_model_exit_initialization(m, why);
    }
    if (rg_model_check_state(m, bytes, size, why) != RG_DONE) {
        return RG_REFUSED;
    }
    rg_state_header h;
    memcpy(&h, bytes, sizeof h);
    double *fields[STATE_FIELDS];
    size_t sizes[STATE_FIELDS], at = sizeof h;
    state_fields(m, fields, sizes);
    for (int f = 0; f < STATE_FIELDS; at += sizes[f++]) {
        if (sizes[f] > 0) {
            memcpy(fields[f], bytes + at, sizes[f]);
        }
    }
    rg_stream *rail = &m->stream;
    m->flags[RG_ATTR_START_STATIC] = h.start_static != 0;
    m->flags[RG_ATTR_CROSS_COUPLING] = h.cross_coupling != 0;
    m->flags[RG_ATTR_DELAYED_INPUTS] = h.delayed_inputs != 0;
    place_observers(m);
    for (int i = N_STREAMS - 1; i >= 0; i--) { /* a quantity stream's samples and inputs are the rail's */
        rg_stream *s = stream_of(m, i);
        s->cross_coupling = m->flags[RG_ATTR_CROSS_COUPLING];
        rg_stream_resume_as(s, rail, h.head, h.interval);
    }
    m->steps_done = h.steps_done;
    m->problem[0] = '\0';
    invalidate(m);
    return RG_DONE;
}
