/* railgreen native runtime: streaming convolution (see rail_stream.h and core/streaming.py). */
#include "rail_stream.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static int64_t slot_of(const rg_stream *s, int64_t lag)
{
    int64_t m = s->kernel->n_lags, slot = (s->head - lag) % m;
    return slot < 0 ? slot + m : slot;
}

static void update_stencil(rg_stream *s, int j, int64_t slot)
{
    int64_t at = (int64_t)j * s->kernel->n_lags + slot;
    rg_bay_stencil(s->kernel, s->position[at], &s->bay[at], &s->first[at], &s->weights[4 * at]);
}

/* Write the live samples: linear from the last communication point (lag `interval`) to the inputs. */
static void refresh_live(rg_stream *s)
{
    int64_t m = s->kernel->n_lags, live = s->interval < m ? s->interval : m;
    for (int64_t lag = 0; lag < live; lag++) {
        double fraction = (double)(s->interval - lag) / (double)s->interval;
        int64_t slot = slot_of(s, lag);
        for (int j = 0; j < s->n; j++) {
            for (int q = 0; q < 2; q++) {
                double start = s->anchor[q * s->n + j], current = s->inputs[q * s->n + j];
                (q == 0 ? s->force : s->position)[j * m + slot] = start + (current - start) * fraction;
            }
            update_stencil(s, j, slot);
        }
    }
}

int rg_stream_init(rg_stream *s, const rg_kernel *kernel, int n, int n_obs, const double *observers,
                   int cross_coupling)
{
    memset(s, 0, sizeof *s);
    size_t ring = (size_t)n * (size_t)kernel->n_lags;
    s->kernel = kernel;
    s->n = n;
    s->n_obs = n_obs;
    s->cross_coupling = cross_coupling;
    s->observers = malloc((size_t)(n_obs + 1) * sizeof(double));
    s->force = calloc(ring, sizeof(double));
    s->position = calloc(ring, sizeof(double));
    s->bay = calloc(ring, sizeof(int64_t));
    s->first = calloc(ring, sizeof(int64_t));
    s->weights = calloc(4 * ring, sizeof(double));
    s->inputs = calloc(2 * (size_t)n, sizeof(double));
    s->anchor = calloc(2 * (size_t)n, sizeof(double));
    if (!s->observers || !s->force || !s->position || !s->bay || !s->first || !s->weights || !s->inputs || !s->anchor) {
        rg_stream_free(s);
        return -1;
    }
    if (n_obs > 0) {
        memcpy(s->observers, observers, (size_t)n_obs * sizeof(double));
    }
    s->interval = 1;
    return 0;
}

void rg_stream_free(rg_stream *s)
{
    free(s->observers);
    free(s->force);
    free(s->position);
    free(s->bay);
    free(s->first);
    free(s->weights);
    free(s->inputs);
    free(s->anchor);
    memset(s, 0, sizeof *s);
}

void rg_stream_start(rg_stream *s, const double *forces, const double *positions, int is_static, const double *speeds)
{
    int64_t m = s->kernel->n_lags;
    rg_stream_set_inputs(s, forces, positions);
    for (int j = 0; j < s->n; j++) {
        s->anchor[j] = is_static ? forces[j] : 0.0;
        s->anchor[s->n + j] = positions[j];
        double back = speeds ? speeds[j] * s->kernel->dt : 0.0;
        for (int64_t lag = 0; lag < m; lag++) {  /* head = 0: lag l sits in slot (-l) mod M */
            int64_t slot = lag == 0 ? 0 : m - lag;
            s->force[j * m + slot] = s->anchor[j];
            s->position[j * m + slot] = s->anchor[s->n + j] - back * (double)lag;
            update_stencil(s, j, slot);
        }
    }
    s->head = 0;
    s->interval = 1;
    s->steps = 0;
    refresh_live(s);
}

void rg_stream_set_inputs(rg_stream *s, const double *forces, const double *positions)
{
    memcpy(s->inputs, forces, (size_t)s->n * sizeof(double));
    memcpy(s->inputs + s->n, positions, (size_t)s->n * sizeof(double));
    refresh_live(s);
}

void rg_stream_advance(rg_stream *s, int64_t n_samples)
{
    refresh_live(s);
    memcpy(s->anchor, s->inputs, 2 * (size_t)s->n * sizeof(double));
    s->head = (s->head + n_samples) % s->kernel->n_lags;
    s->interval = n_samples;
    s->steps += n_samples;
    refresh_live(s);
}

/* sum over stream lags lo..hi-1 of K_{lag + lead}(x, source j) F_j: one receiver, one source. */
static double pair_sum(const rg_stream *s, int j, double x, int64_t lo, int64_t hi, int64_t lead)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags, bay_r, y0;
    double wy[4];
    rg_bay_stencil(k, x, &bay_r, &y0, wy);
    const double *force = s->force + j * m, *position = s->position + j * m, *weights = s->weights + 4 * j * m;
    const int64_t *bay = s->bay + j * m, *first = s->first + j * m;
    double total = 0.0;
    int64_t slot = slot_of(s, lo);
    for (int64_t lag = lo; lag < hi; lag++) {
        if (force[slot] != 0.0) {
            total += force[slot] * rg_kernel_value(k, lag + lead, bay_r - bay[slot], first[slot], weights + 4 * slot,
                                                   y0, wy, fabs(x - position[slot]));
        }
        slot = slot == 0 ? m - 1 : slot - 1;
    }
    return total;
}

/* out[r] = sum over sources and stream lags lo..hi-1 of K_{lag + lead}(receiver r, source) F. */
static void evaluate_at(const rg_stream *s, const double *receivers, int n_receivers, int64_t lo, int64_t hi,
                        int64_t lead, double *out)
{
    for (int r = 0; r < n_receivers; r++) {
        out[r] = 0.0;
        for (int j = 0; j < s->n; j++) {
            if (s->cross_coupling || r >= s->n || r == j) {
                out[r] += pair_sum(s, j, receivers[r], lo, hi, lead);
            }
        }
    }
}

/* Contacts (first n) then observers, into receivers[n + n_obs]. */
static void receivers_with_observers(const rg_stream *s, const double *contacts, double *receivers)
{
    memcpy(receivers, contacts, (size_t)s->n * sizeof(double));
    memcpy(receivers + s->n, s->observers, (size_t)s->n_obs * sizeof(double));
}

void rg_stream_displacements(rg_stream *s, double *out)
{
    double receivers[s->n + s->n_obs];
    receivers_with_observers(s, s->inputs + s->n, receivers);
    evaluate_at(s, receivers, s->n + s->n_obs, 0, s->kernel->n_lags, 0, out);
}

void rg_stream_previous_displacements(rg_stream *s, double *out)
{
    double contacts[s->n], receivers[s->n + s->n_obs];
    int64_t m = s->kernel->n_lags, slot = slot_of(s, 1);
    for (int j = 0; j < s->n; j++) {
        contacts[j] = s->position[j * m + slot];
    }
    receivers_with_observers(s, contacts, receivers);
    evaluate_at(s, receivers, s->n + s->n_obs, 1, m, -1, out);
}

/* Contact positions `samples` dt after now, linear from lag known_lag (speeds, else the last two samples). */
static void extrapolated(const rg_stream *s, int64_t samples, int64_t known_lag, const double *speeds, double *out)
{
    int64_t m = s->kernel->n_lags, slot0 = slot_of(s, known_lag), slot1 = slot_of(s, known_lag + 1);
    for (int j = 0; j < s->n; j++) {
        double known = s->position[j * m + slot0];
        double per_sample = speeds ? speeds[j] * s->kernel->dt : known - s->position[j * m + slot1];
        out[j] = known + (double)(samples + known_lag) * per_sample;
    }
}

void rg_stream_predicted(rg_stream *s, int64_t known_lag, const double *speeds, double *out)
{
    double ahead[s->n];
    extrapolated(s, 1, known_lag, speeds, ahead);
    evaluate_at(s, ahead, s->n, 1, s->kernel->n_lags - 1, 1, out);
}

void rg_stream_compliances(rg_stream *s, int64_t known_lag, const double *speeds, double *c0, double *c1)
{
    double ahead[s->n], now[s->n];
    extrapolated(s, 1, known_lag, speeds, ahead);
    extrapolated(s, 0, known_lag, speeds, now);
    for (int j = 0; j < s->n; j++) {
        c0[j] = rg_kernel_evaluate(s->kernel, ahead[j], ahead[j], 0);
        c1[j] = rg_kernel_evaluate(s->kernel, ahead[j], now[j], 1);
    }
}

void rg_stream_restore(rg_stream *s, const double *force, const double *position, const double *inputs,
                       const double *anchor, int64_t head, int64_t interval, int64_t steps)
{
    int64_t m = s->kernel->n_lags;
    memcpy(s->force, force, (size_t)(s->n * m) * sizeof(double));
    memcpy(s->position, position, (size_t)(s->n * m) * sizeof(double));
    memcpy(s->inputs, inputs, 2 * (size_t)s->n * sizeof(double));
    memcpy(s->anchor, anchor, 2 * (size_t)s->n * sizeof(double));
    s->head = head;
    s->interval = interval;
    s->steps = steps;
    for (int j = 0; j < s->n; j++) {
        for (int64_t slot = 0; slot < m; slot++) {
            update_stencil(s, j, slot);
        }
    }
}
