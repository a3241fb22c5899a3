/* railgreen native runtime: streaming convolution (see rail_stream.h and core/streaming.py). */
#include "rail_stream.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int64_t slot_of(const rg_stream *s, int64_t lag)
{
    int64_t m = s->kernel->n_lags, slot = (s->head + lag) % m;  /* slots ascend with the lag */
    return slot < 0 ? slot + m : slot;
}

/* Source j's index among the standing ones (rg_stream_stand_still), or -1 if it moves. */
static int standing_of(const rg_stream *s, int j)
{
    int index = j - (s->n - s->standing);
    return index >= 0 ? index : -1;
}

static void update_seen(rg_stream *s, int j, int64_t slot);

static void update_stencil(rg_stream *s, int j, int64_t slot)
{
    int64_t m = s->kernel->n_lags, at = (int64_t)j * m + slot, index = standing_of(s, j);
    double weights[4];
    if (index >= 0 && s->position[at] == s->standing_x[index]) { /* a standing source: its stencil, once */
        s->bay[at] = s->standing_bay[index];
        s->first[at] = s->standing_first[index];
        memcpy(weights, s->standing_weights + 4 * index, sizeof weights);
    } else {
        rg_bay_stencil(s->kernel, s->position[at], &s->bay[at], &s->first[at], weights);
    }
    for (int a = 0; a < 4; a++) {
        s->scaled[(4 * j + a) * m + slot] = s->force[at] * weights[a];
    }
    if (s->seen_taper != NULL && index < 0) {
        update_seen(s, j, slot);
    }
}

/* The run of the sample in `slot`, from its older neighbour's (which must be up to date). */
static void update_run(rg_stream *s, int j, int64_t slot)
{
    int64_t m = s->kernel->n_lags, at = (int64_t)j * m + slot;
    int same = slot + 1 < m && s->bay[at + 1] == s->bay[at] && s->first[at + 1] == s->first[at];
    s->run[at] = same ? s->run[at + 1] + 1 : 1;
}

/* Every sample's run, the oldest first. */
static void update_runs(rg_stream *s)
{
    for (int64_t lag = s->kernel->n_lags - 1; lag >= 0; lag--) {
        for (int j = 0; j < s->n; j++) {
            update_run(s, j, slot_of(s, lag));
        }
    }
}

/* Write the live samples: linear from the last communication point (lag `interval`) to the inputs; the oldest
 * first, so that each run is counted on from an up-to-date neighbour. */
static void refresh_live(rg_stream *s)
{
    int64_t m = s->kernel->n_lags, live = s->interval < m ? s->interval : m;
    for (int64_t lag = live - 1; lag >= 0; lag--) {
        double fraction = (double)(s->interval - lag) / (double)s->interval;
        int64_t slot = slot_of(s, lag);
        for (int j = 0; j < s->n; j++) {
            double sample[2];
            for (int q = 0; q < 2; q++) {
                double start = s->anchor[q * s->n + j], current = s->inputs[q * s->n + j];
                sample[q] = start + (current - start) * fraction;
            }
            double *force = s->force + j * m + slot, *position = s->position + j * m + slot;
            if (memcmp(force, &sample[0], sizeof(double)) != 0 || memcmp(position, &sample[1], sizeof(double)) != 0) {
                *force = sample[0]; /* (the same bits when one of several inputs was set: the stencil is up to date) */
                *position = sample[1];
                update_stencil(s, j, slot);
            }
            update_run(s, j, slot);
        }
    }
}

int rg_stream_init(rg_stream *s, const rg_kernel *kernel, int n, int n_obs, const double *observers,
                   int cross_coupling, int fast)
{
    memset(s, 0, sizeof *s);
    size_t ring = (size_t)n * (size_t)kernel->n_lags;
    s->kernel = kernel;
    s->n = n;
    s->n_obs = n_obs;
    s->cross_coupling = cross_coupling;
    s->observers = malloc((size_t)(n_obs + 1) * sizeof(double));
    s->force = calloc(ring + RG_TABLE_PADDING, sizeof(double)); /* (whole vectors are read past a slice's end) */
    s->position = calloc(ring, sizeof(double));
    s->bay = calloc(ring, sizeof(int64_t));
    s->first = calloc(ring, sizeof(int64_t));
    s->run = calloc(ring, sizeof(int64_t));
    s->scaled = calloc(4 * ring + RG_TABLE_PADDING, sizeof(double)); /* (whole vectors are read past a run's end) */
    s->inputs = calloc(2 * (size_t)n, sizeof(double));
    s->anchor = calloc(2 * (size_t)n, sizeof(double));
    s->fast = fast;
    if (!s->observers || !s->force || !s->position || !s->bay || !s->first || !s->run || !s->scaled || !s->inputs ||
        !s->anchor || (fast && rg_far_init(&s->far, kernel, n, n + n_obs, cross_coupling) != 0)) {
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
    free(s->run);
    free(s->scaled);
    free(s->inputs);
    free(s->anchor);
    free(s->standing_x);
    free(s->standing_bay);
    free(s->standing_first);
    free(s->standing_weights);
    free(s->standing_rows);
    free(s->standing_receiver_rows);
    free(s->standing_pairs);
    free(s->seen_taper);
    free(s->seen_weights);
    free(s->seen_first);
    rg_far_free(&s->far);
    memset(s, 0, sizeof *s);
}

/* Samples the far field's time is behind the stream's with the ring head at `head`: it moves on in batches, at the
 * times whose samples since the start (mod M) are a multiple of RG_FAR_BATCH (so it is derived, not stored). */
static int64_t far_behind(const rg_stream *s, int64_t head)
{
    int64_t m = s->kernel->n_lags;
    return ((m - head) % m) % RG_FAR_BATCH;
}

/* First stream lag held by the far field, with the far field `behind` samples behind and a live interval of
 * `interval` samples: L + behind, or the live interval if longer (at most M). */
static int64_t far_start(const rg_stream *s, int64_t behind, double interval)
{
    double m = (double)s->kernel->n_lags, end = fmax((double)(s->kernel->near_lags + behind), interval);
    return (int64_t)fmin(end, m);
}

static int64_t near_end(const rg_stream *s)
{
    return far_start(s, far_behind(s, s->head), (double)s->interval);
}

/* Pole weights weight[Q][2], seen `shift` samples later, of a ring sample that stands for `count` equal samples
 * from its stream lag on: sum_{j < count} lambda^(lag + j + shift - L) (count infinite: for ever); a single
 * sample keeps its plain power (lambda^0 stays exactly 1). As streaming.py's _pole_weights. */
static void pole_weights(const rg_stream *s, int64_t lag, double count, double shift, double *weight)
{
    const rg_kernel *k = s->kernel;
    double power = (double)lag + shift - (double)k->near_lags;
    const double *tabled = s->fast ? rg_far_powers(&s->far, power) : NULL; /* a batch's powers (0: exactly 1) */
    if (tabled != NULL) {
        memcpy(weight, tabled, (size_t)(2 * k->n_poles) * sizeof(double));
    }
    for (int64_t q = 0; q < k->n_poles; q++) {
        const double *pole = k->poles + 2 * q;
        if (tabled == NULL) {
            rg_pole_power(pole, power, weight + 2 * q);
        }
        if (count > 1.0) {
            double rest[2] = {0.0, 0.0}, one_minus[2] = {1.0 - pole[0], -pole[1]};
            if (isfinite(count)) {
                rg_pole_power(pole, count, rest);
            }
            double factor[2] = {1.0 - rest[0], -rest[1]}, d = one_minus[0] * one_minus[0] + one_minus[1] * one_minus[1];
            double ratio[2] = {(factor[0] * one_minus[0] + factor[1] * one_minus[1]) / d,
                               (factor[1] * one_minus[0] - factor[0] * one_minus[1]) / d};
            double re = weight[2 * q] * ratio[0] - weight[2 * q + 1] * ratio[1];
            double im = weight[2 * q] * ratio[1] + weight[2 * q + 1] * ratio[0];
            weight[2 * q] = re;
            weight[2 * q + 1] = im;
        }
    }
}

/* Samples a ring sample stands for: 1, and for the oldest (lag M - 1) of a live interval of `span` > M samples,
 * all of it from there on (span infinite: for ever). */
static double sample_count(const rg_stream *s, int64_t lag, double span)
{
    int64_t last = s->kernel->n_lags - 1;
    return lag == last && span > (double)(last + 1) ? span - (double)last : 1.0;
}

/* Hand the committed samples at stream lags lo..hi-1 to the far field, oldest first, contact by contact,
 * with their weights `shift` samples later (the live interval having been `span`): a run of equal samples
 * (a standing load, the static start) goes in as one sample with the run's summed weight. */
static void absorb_lags(rg_stream *s, int64_t lo, int64_t hi, double shift, double span)
{
    int64_t m = s->kernel->n_lags, poles = 2 * s->kernel->n_poles;
    double weight[2 * RG_MAX_POLES], single[RG_FAR_BATCH * poles]; /* a lag's single-sample weights, by lag */
    int64_t single_done = 0; /* bit l - lo: lag l's are in single (the same for every source) */
    for (int j = 0; j < s->n; j++) {
        double count = 0.0;
        for (int64_t lag = hi - 1; lag >= lo; lag--) {
            int64_t at = j * m + slot_of(s, lag);
            count += sample_count(s, lag, span);
            if (lag > lo) {
                int64_t newer = j * m + slot_of(s, lag - 1);
                if (s->position[newer] == s->position[at] && s->force[newer] == s->force[at]) {
                    continue; /* the run goes on */
                }
            }
            if (count == 1.0 && lag - lo < RG_FAR_BATCH) {
                if (!(single_done >> (lag - lo) & 1)) {
                    pole_weights(s, lag, 1.0, shift, single + (lag - lo) * poles);
                    single_done |= (int64_t)1 << (lag - lo);
                }
                memcpy(weight, single + (lag - lo) * poles, (size_t)poles * sizeof(double));
            } else {
                pole_weights(s, lag, count, shift, weight);
            }
            rg_far_absorb(&s->far, j, s->position[at], s->force[at], weight);
            count = 0.0;
        }
        rg_far_flush(&s->far);
    }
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
            int64_t slot = lag;  /* head = 0 */
            s->force[j * m + slot] = s->anchor[j];
            s->position[j * m + slot] = s->anchor[s->n + j] - back * (double)lag;
            update_stencil(s, j, slot);
        }
    }
    s->head = 0;
    s->interval = 1;
    update_runs(s);
    refresh_live(s);
    if (s->fast) {
        s->far.cross_coupling = s->cross_coupling; /* (which sources each receiver's far field counts) */
        rg_far_reset(&s->far);
        absorb_lags(s, s->kernel->near_lags, m, 0.0, INFINITY);
    }
}

void rg_stream_set_inputs(rg_stream *s, const double *forces, const double *positions)
{
    memcpy(s->inputs, forces, (size_t)s->n * sizeof(double));
    memcpy(s->inputs + s->n, positions, (size_t)s->n * sizeof(double));
    refresh_live(s);
}

double rg_contact_speed(double v, double x, double previous_x, double previous_step)
{
    return v != 0.0 || !(previous_step > 0.0) ? v : (x - previous_x) / previous_step;
}

rg_real_text rg_format_real(double value)
{
    rg_real_text out = {"nan"};  /* NaN whatever its sign bit, as Python prints it */
    for (int digits = 1; digits <= 17 && !isnan(value); digits++) {
        snprintf(out.text, sizeof out.text, "%.*g", digits, value);
        if (strtod(out.text, NULL) == value) {
            break;
        }
    }
    return out;
}

int rg_samples_of_step(char *pending, double current_time, double step_size, double dt, double *samples, char *why,
                       size_t size)
{
    if (pending[0] != '\0') {
        snprintf(why, size, "step at t = %s refused: %s", rg_format_real(current_time).text, pending);
        pending[0] = '\0';
        return -1;
    }
    return rg_step_samples(step_size, dt, samples, why, size);
}

int rg_step_samples(double step_size, double dt, double *samples, char *why, size_t size)
{
    double count = isfinite(step_size) ? step_size / dt : NAN;
    double whole = isfinite(count) ? nearbyint(count) : count;  /* ties to even, as Python's round */
    int accepted = count >= 1 - RG_STEP_TOLERANCE && fabs(count - whole) <= RG_STEP_TOLERANCE * fmax(1.0, count);
    if (accepted && !isinf(count)) {
        *samples = whole;
        return 0;
    }
    rg_real_text step = rg_format_real(step_size), time_step = rg_format_real(dt); /* for the reason only */
    if (isinf(count) && count > 0) {
        snprintf(why, size, "communication step %s s refused: it exceeds the longest step this runtime counts in "
                 "kernel time steps of %s s", step.text, time_step.text);
        return -1;
    }
    snprintf(why, size, "communication step %s s refused: it must be a positive integer multiple of the kernel "
             "time step %s s", step.text, time_step.text);
    return -1;
}

void rg_stream_advance(rg_stream *s, double n_samples)
{
    int64_t m = s->kernel->n_lags, shift = (int64_t)fmod(n_samples, (double)m);
    refresh_live(s);
    int64_t head = ((s->head - shift) % m + m) % m;
    if (s->fast) { /* the far field's time moves on to its last batch time; the samples far after the step go in */
        int64_t behind = far_behind(s, s->head), behind_after = far_behind(s, head);
        double moved = n_samples + (double)(behind - behind_after); /* >= 0; 0: no batch time passed */
        if (moved > 0.0) {
            rg_far_begin_decay(&s->far, moved);
        }
        double first = (double)far_start(s, behind_after, n_samples) - n_samples; /* its stream lag now */
        absorb_lags(s, first > 0.0 ? (int64_t)first : 0, near_end(s), n_samples - (double)behind_after,
                    (double)s->interval);
        rg_far_settle(&s->far);
    }
    memcpy(s->anchor, s->inputs, 2 * (size_t)s->n * sizeof(double));
    s->head = head;
    s->interval = (int64_t)fmin(n_samples, RG_LONGEST_RAMP);
    refresh_live(s);
}

/* The hot path: one receiver (an rg_point) and one source over the near lags, 4 lags at a time on rail_simd.h's
 * vectors (each lane the IEEE operations of the scalar code, so only the order of the final sums differs from
 * kernel.py's). */

/* A source's samples in consecutive ring slots (the lags l0.. in order): views into rg_stream, and per sample its
 * distance from the receiver (m), its range taper there (0 beyond the range) and its force times the taper where
 * the reference table reaches (N, 0 elsewhere). The buffers hold 4 zero samples more: whole vectors at the end. */
#define SEGMENT_LAGS 256
typedef struct {
    const double *scaled;  /* [4][M] from the first sample: F wp_a, N */
    const int64_t *bay, *first, *run;
    int64_t l0, count;     /* kernel lag of the first sample, number of samples */
    int untapered;         /* 1: every sample within the untapered range (taper 1) */
    double distance[SEGMENT_LAGS + 4], taper[SEGMENT_LAGS + 4], loaded[SEGMENT_LAGS + 4];
} segment;

/* The tables of lags 0..stride-1: the kernel's full ones, or the compact near ones (lags < L). */
typedef struct {
    const double *support, *reference;
    int64_t stride;
} lag_table;

/* The reference table's values column[c][lane] (lanes: 4 lags from lag i of the segment) at the 4 nodes from each
 * lane's first node f[lane] (lanes past the segment's end: its last lag); rows copied whole where the lanes share
 * their first node. */
RG_HOT void reference_columns(const lag_table *t, const segment *g, int64_t i, const int64_t f[4], double column[4][4])
{
    int64_t m = t->stride;
    const double *base = t->reference + g->l0;
    if (f[0] == f[1] && f[0] == f[2] && f[0] == f[3] && i + 4 <= g->count) {
        for (int c = 0; c < 4; c++) {
            memcpy(column[c], base + (f[0] + c) * m + i, 4 * sizeof(double));
        }
        return;
    }
    for (int lane = 0; lane < 4; lane++) {
        const double *values = base + f[lane] * m + (i + lane < g->count ? i + lane : g->count - 1);
        for (int c = 0; c < 4; c++) {
            column[c][lane] = values[c * m];
        }
    }
}

/* sum over the segment of F g_ref(|x - xi|, lag) (tapered): 4 lags at a time, each on its own stencil (lanes past
 * the end read the last lag's column and weigh nothing). */
RG_HOT double reference_sum(const rg_kernel *k, const lag_table *t, const segment *g)
{
    int64_t last = k->ref_nodes - 1;
    rg_v4d total = RG_SPLAT4(0.0), step = RG_SPLAT4(k->reference_step);
    for (int64_t i = 0; i < g->count; i += 4) {
        rg_v4d u = RG_LOAD4(g->distance + i) / step, w[4];
        int64_t f[4] = {rg_stencil_first(u[0], last), rg_stencil_first(u[1], last), rg_stencil_first(u[2], last),
                        rg_stencil_first(u[3], last)};
        double column[4][4];
        reference_columns(t, g, i, f, column);
        rg_v4d s = u - (rg_v4d){(double)f[0], (double)f[1], (double)f[2], (double)f[3]};
        LAGRANGE_WEIGHTS(s, w);
        total += RG_LOAD4(g->loaded + i) * (w[0] * RG_LOAD4(column[0]) + w[1] * RG_LOAD4(column[1]) +
                                            w[2] * RG_LOAD4(column[2]) + w[3] * RG_LOAD4(column[3]));
    }
    return RG_SUM4(total);
}

/* Lane masks: all four lanes, then the first 1, 2, 3 (the last vector of a run of len lags: lane_masks[len % 4]). */
static const double lane_masks[4][4] = {{1.0, 1.0, 1.0, 1.0}, {1.0, 0.0, 0.0, 0.0}, {1.0, 1.0, 0.0, 0.0},
                                        {1.0, 1.0, 1.0, 0.0}};

/* The scaled forces of lags i..i+3 of a run of len, times the taper (NULL: 1), lanes past the run masked off. */
RG_HOT void run_loads(const double *f, const double *taper, int64_t i, int64_t len, const rg_v4d *last,
                      rg_v4d *loads)
{
    *loads = RG_LOAD4(f + i);
    if (taper != NULL) {
        *loads *= RG_LOAD4(taper + i);
    }
    if (i + 4 > len) {
        *loads *= *last;
    }
}

/* Support part of `len` lags on one source stencil from `block` (the table at its first node pair and
 * first lag): sum_l taper(l) sum_a (F wp_a)(l) sum_b wy_b T[a][b][l] (taper NULL: 1). Whole vectors: the last one
 * reads up to 3 lags past the run (finite values of the ring, the table, or their zero padding) and masks them. */
RG_HOT double run_support(const rg_kernel *k, const lag_table *t, const double *block, const double *scaled,
                          const double *taper, int64_t len, const double wy[4])
{
    int64_t m = t->stride, nn = k->nodes, ring = k->n_lags; /* table rows m apart, scaled rows a ring apart */
    rg_v4d w0 = RG_SPLAT4(wy[0]), w1 = RG_SPLAT4(wy[1]), w2 = RG_SPLAT4(wy[2]), w3 = RG_SPLAT4(wy[3]);
    rg_v4d lanes = RG_SPLAT4(0.0), last = RG_LOAD4(lane_masks[len % 4]);
    for (int a = 0; a < 4; a++) {
        const double *r0 = block + a * nn * m, *r1 = r0 + m, *r2 = r1 + m, *r3 = r2 + m, *f = scaled + a * ring;
        for (int64_t i = 0; i < len; i += 4) {
            rg_v4d loads;
            run_loads(f, taper, i, len, &last, &loads);
            lanes += loads * (w0 * RG_LOAD4(r0 + i) + w1 * RG_LOAD4(r1 + i) + w2 * RG_LOAD4(r2 + i) +
                              w3 * RG_LOAD4(r3 + i));
        }
    }
    return RG_SUM4(lanes);
}

/* run_support at a standing receiver from its own rows (summed over its stencil already; row a: source node a of
 * the block, span apart): sum_l taper(l) sum_a (F wp_a)(l) R_a[l], whole vectors as run_support. */
RG_HOT double run_receiver_rows(const rg_kernel *k, const double *block, const double *scaled, const double *taper,
                                int64_t len)
{
    int64_t span = k->near_span, ring = k->n_lags;
    rg_v4d lanes = RG_SPLAT4(0.0), last = RG_LOAD4(lane_masks[len % 4]);
    for (int a = 0; a < 4; a++) {
        const double *row = block + a * span, *f = scaled + a * ring;
        for (int64_t i = 0; i < len; i += 4) {
            rg_v4d loads;
            run_loads(f, taper, i, len, &last, &loads);
            lanes += loads * RG_LOAD4(row + i);
        }
    }
    return RG_SUM4(lanes);
}

/* The support part of the segment's lags i..end-1, on one source stencil in range. */
RG_HOT double run_total(const rg_kernel *k, const lag_table *t, const rg_point *r, const segment *g, int64_t i,
                        int64_t end)
{
    int64_t offset = r->bay - g->bay[i];
    if (offset < -k->bays || offset > k->bays) {
        return 0.0;
    }
    int64_t corner = ((offset + k->bays) * k->nodes + g->first[i]) * k->nodes + r->first; /* of the 4 x 4 block */
    const double *block = t->support + corner * t->stride + g->l0 + i;
    return run_support(k, t, block, g->scaled + i, g->untapered ? NULL : g->taper + i, end - i, r->weights);
}

/* sum over the segment of the support part, in runs of lags whose source stays on one stencil in range: the
 * stream's runs where every sample is untapered, else found here (the same runs where both apply). */
RG_HOT double support_sum(const rg_kernel *k, const lag_table *t, const rg_point *r, const segment *g)
{
    double total = 0.0;
    for (int64_t i = 0; i < g->count;) {
        int64_t end = i + 1;
        if (g->untapered) {
            end = i + (g->run[i] < g->count - i ? g->run[i] : g->count - i);
        } else if (!(g->taper[i] > 0.0)) {
            i++;
            continue;
        } else {
            while (end < g->count && g->bay[end] == g->bay[i] && g->first[end] == g->first[i] && g->taper[end] > 0.0) {
                end++;
            }
        }
        total += run_total(k, t, r, g, i, end);
        i = end;
    }
    return total;
}

/* The segment's views into the ring: `count` samples of source j from ring slot `slot`, table lag l0 first. */
RG_HOT void segment_views(const rg_stream *s, int j, int64_t slot, int64_t l0, int64_t count, segment *g)
{
    int64_t m = s->kernel->n_lags;
    g->scaled = s->scaled + 4 * j * m + slot;
    g->bay = s->bay + j * m + slot;
    g->first = s->first + j * m + slot;
    g->run = s->run + j * m + slot;
    g->l0 = l0;
    g->count = count;
}

/* The segment of `count` samples of source j from ring slot `slot` (table lag l0 first) seen from receiver r; 0 if
 * none of them is in range (the buffers then left unwritten). */
RG_HOT int fill_segment(const rg_stream *s, int j, const rg_point *r, int64_t slot, int64_t l0, int64_t count,
                        segment *g)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags;
    const double *force = s->force + j * m + slot, *position = s->position + j * m + slot;
    double reach = (double)(k->ref_nodes - 1) * k->reference_step, nearest = INFINITY, farthest = 0.0;
    for (int64_t i = 0; i < count; i++) {
        double distance = fabs(r->x - position[i]);
        g->distance[i] = distance;
        nearest = distance < nearest ? distance : nearest;
        farthest = distance > farthest ? distance : farthest;
    }
    if (!(nearest <= k->influence_range)) {
        return 0;
    }
    g->untapered = farthest <= k->influence_range - k->taper && farthest <= reach;
    if (g->untapered) { /* the common case: all inside, taper 1 */
        for (int64_t i = 0; i < count; i++) {
            g->taper[i] = 1.0;
            g->loaded[i] = force[i]; /* (times the taper 1: exact) */
        }
    } else {
        for (int64_t i = 0; i < count; i++) {
            double distance = g->distance[i];
            g->taper[i] = distance <= k->influence_range ? rg_range_taper(k, distance) : 0.0;
            g->loaded[i] = distance <= reach ? force[i] * g->taper[i] : 0.0;
        }
    }
    for (int64_t i = count; i < count + 4; i++) {
        g->distance[i] = g->taper[i] = g->loaded[i] = 0.0;
    }
    segment_views(s, j, slot, l0, count, g);
    return 1;
}

/* sum over stream lags lo..hi-1 of one source's samples seen from one receiver at table lag lag + shift, in segments
 * that do not wrap around the ring: the kernel table (tapered, the reference part and the support part), or with
 * `poles` the pole table (the far field's lags: the support layout alone, untapered, in every bay it covers). */
RG_HOT double segments_sum(const rg_stream *s, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t shift,
                           const lag_table *t, int poles)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags;
    double total = 0.0;
    segment g;
    for (int64_t lag = lo; lag < hi;) {
        int64_t slot = slot_of(s, lag), count = m - slot < hi - lag ? m - slot : hi - lag;
        count = count < SEGMENT_LAGS ? count : SEGMENT_LAGS;
        if (poles) {
            segment_views(s, j, slot, lag + shift, count, &g);
            g.untapered = 1;
            total += support_sum(k, t, r, &g);
        } else if (fill_segment(s, j, r, slot, lag + shift, count, &g)) {
            total += reference_sum(k, t, &g) + support_sum(k, t, r, &g);
        }
        lag += count;
    }
    return total;
}

/* *total = sum over stream lags lo..hi-1 of K_{lag + lead}(x, source j) F_j: one receiver, one source; with the fast
 * method the kernel lags from L on from the pole table (lags below near_span). */
RG_HOT void pair_sum_body(const rg_stream *s, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                          double *total)
{
    const rg_kernel *k = s->kernel;
    int64_t split = s->fast ? k->near_lags - lead : hi;
    split = split < lo ? lo : split > hi ? hi : split;
    lag_table t = {k->table_support, k->table_reference, k->table_lags};
    if (split + lead <= k->near_lags) { /* only near lags: the compact tables */
        t = (lag_table){k->near_support, k->near_reference, k->near_lags};
    }
    lag_table poles = {k->pole_support, NULL, k->near_span - k->near_lags};
    *total = segments_sum(s, j, r, lo, split, lead, &t, 0) +
             segments_sum(s, j, r, split, hi, lead - k->near_lags, &poles, 1);
}

RG_DISPATCH(pair_sum, (const rg_stream *s, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                       double *total), (s, j, r, lo, hi, lead, total), s->kernel->wide)

/* ---- sources that stand still (rg_stream_stand_still) --------------------------------------------- */
/* Row (offset, y) of source j's rows, or with `seen` the row (offset, p) of receiver j's: the kernel's support rows
 * (offset, node p of the source, node y of the receiver) summed over j's stencil at its end, near lags then the
 * pole table's. */
static void stencil_summed_rows(const rg_kernel *k, const double *wp, int64_t first, int seen, double *rows)
{
    int64_t offsets = 2 * k->bays + 1, nn = k->nodes, span = k->near_span, near = k->near_lags, poles = span - near;
    for (int64_t o = 0; o < offsets; o++) {
        for (int64_t other = 0; other < nn; other++) {
            double *row = rows + (o * nn + other) * span;
            for (int a = 0; a < 4; a++) {
                int64_t block = seen ? (o * nn + other) * nn + first + a : (o * nn + first + a) * nn + other;
                for (int64_t l = 0; l < near; l++) {
                    row[l] += wp[a] * k->near_support[block * near + l];
                }
                for (int64_t l = 0; l < poles; l++) {
                    row[near + l] += wp[a] * k->pole_support[block * poles + l];
                }
            }
        }
    }
}

static void standing_values(const rg_stream *s, int j, const rg_point *r, int64_t count, double *out);

/* The rings of the moving sources' samples as the standing receivers see them (rg_stream.seen_*), from the ring
 * as it stands: 0, or -1 out of memory. */
static int seen_rings(rg_stream *s)
{
    int64_t m = s->kernel->n_lags, moving = s->n - s->standing;
    size_t ring = (size_t)(s->standing * moving * m);
    s->seen_taper = calloc(ring + RG_TABLE_PADDING, sizeof(double));
    s->seen_weights = calloc(4 * ring + RG_TABLE_PADDING, sizeof(double));
    s->seen_first = calloc(ring + RG_TABLE_PADDING, sizeof(int64_t));
    if (s->seen_taper == NULL || s->seen_weights == NULL || s->seen_first == NULL) {
        return -1;
    }
    for (int j = 0; j < moving; j++) {
        for (int64_t slot = 0; slot < m; slot++) {
            update_seen(s, j, slot);
        }
    }
    return 0;
}

int rg_stream_stand_still(rg_stream *s, int standing, const double *positions)
{
    const rg_kernel *k = s->kernel;
    if (!s->fast || standing <= 0) {
        return 0;
    }
    size_t rows = (size_t)((2 * k->bays + 1) * k->nodes * k->near_span), span = (size_t)k->near_span;
    s->standing_x = malloc((size_t)standing * sizeof(double));
    s->standing_bay = malloc((size_t)standing * sizeof(int64_t));
    s->standing_first = malloc((size_t)standing * sizeof(int64_t));
    s->standing_weights = malloc((size_t)(4 * standing) * sizeof(double));
    s->standing_rows = calloc((size_t)standing * rows + RG_TABLE_PADDING, sizeof(double));
    s->standing_receiver_rows = calloc((size_t)standing * rows + RG_TABLE_PADDING, sizeof(double));
    s->standing_pairs = calloc((size_t)(standing * standing) * span, sizeof(double));
    if (s->standing_x == NULL || s->standing_bay == NULL || s->standing_first == NULL ||
        s->standing_weights == NULL || s->standing_rows == NULL ||
        s->standing_receiver_rows == NULL || s->standing_pairs == NULL) {
        return -1;
    }
    s->standing = standing;
    for (int j = 0; j < standing; j++) {
        double *wp = s->standing_weights + 4 * j;
        s->standing_x[j] = positions[j];
        rg_bay_stencil(k, positions[j], &s->standing_bay[j], &s->standing_first[j], wp);
        stencil_summed_rows(k, wp, s->standing_first[j], 0, s->standing_rows + j * rows);
        stencil_summed_rows(k, wp, s->standing_first[j], 1, s->standing_receiver_rows + j * rows);
    }
    if (rg_far_stand_still(&s->far, standing, s->standing_bay, s->standing_first, s->standing_weights) != 0 ||
        (!s->observers_only && seen_rings(s) != 0)) {
        return -1;
    }
    for (int i = 0; i < standing; i++) {
        rg_point at = rg_point_at(k, positions[i]);
        for (int j = 0; j < standing; j++) {
            standing_values(s, s->n - standing + j, &at, (int64_t)span,
                            s->standing_pairs + ((size_t)i * (size_t)standing + (size_t)j) * span);
        }
    }
    return 0;
}

/* A standing source's rows at receiver r (its 4 receiver nodes, span apart), or NULL beyond the bays they hold. */
static const double *standing_rows_at(const rg_stream *s, int index, const rg_point *r)
{
    const rg_kernel *k = s->kernel;
    int64_t offset = r->bay - s->standing_bay[index];
    if (offset < -k->bays || offset > k->bays) {
        return NULL;
    }
    return s->standing_rows + (((int64_t)index * (2 * k->bays + 1) + offset + k->bays) * k->nodes + r->first) *
                              k->near_span;
}

/* The near lags' taper of a standing pair at distance (m) as fill_segment takes it (0 beyond the range), and the
 * reference table's first node and weights (*reference 0 beyond its table). */
static double standing_taper(const rg_kernel *k, double distance, int *reference, int64_t *f, double wr[4])
{
    double reach = (double)(k->ref_nodes - 1) * k->reference_step;
    *reference = distance <= reach && distance <= k->influence_range;
    if (*reference) {
        rg_stencil(distance / k->reference_step, k->ref_nodes - 1, f, wr);
    }
    if (!(distance <= k->influence_range)) {
        return 0.0;
    }
    return distance <= k->influence_range - k->taper && distance <= reach ? 1.0 : rg_range_taper(k, distance);
}

/* Sample `slot` of moving source j as each standing receiver sees it (rg_stream.seen_*): as fill_segment and
 * reference_sum take it. */
static void update_seen(rg_stream *s, int j, int64_t slot)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags, moving = s->n - s->standing;
    double position = s->position[(int64_t)j * m + slot];
    for (int i = 0; i < s->standing; i++) {
        int64_t at = ((int64_t)i * moving + j) * m + slot, first = 0;
        int reference;
        double w[4] = {0.0, 0.0, 0.0, 0.0};
        s->seen_taper[at] = standing_taper(k, fabs(s->standing_x[i] - position), &reference, &first, w);
        s->seen_first[at] = first;
        for (int c = 0; c < 4; c++) {
            s->seen_weights[(((int64_t)i * moving + j) * 4 + c) * m + slot] = reference ? w[c] : 0.0;
        }
    }
}

/* sum over count lags of force[l] sum_c w[c] rows[c][l] (rows `stride` apart), 4 lags at a time: the last vector
 * reads up to 3 lags past the end (of padded tables and rings) and masks them. */
RG_HOT double stencil_dot(const double *force, const double *rows, int64_t stride, const double w[4], int64_t count)
{
    rg_v4d lanes = RG_SPLAT4(0.0), last = RG_LOAD4(lane_masks[count % 4]);
    rg_v4d w0 = RG_SPLAT4(w[0]), w1 = RG_SPLAT4(w[1]), w2 = RG_SPLAT4(w[2]), w3 = RG_SPLAT4(w[3]);
    for (int64_t i = 0; i < count; i += 4) {
        rg_v4d f = RG_LOAD4(force + i);
        if (i + 4 > count) {
            f *= last;
        }
        lanes += f * (w0 * RG_LOAD4(rows + i) + w1 * RG_LOAD4(rows + stride + i) +
                      w2 * RG_LOAD4(rows + 2 * stride + i) + w3 * RG_LOAD4(rows + 3 * stride + i));
    }
    return RG_SUM4(lanes);
}

/* pair_sum_body for standing source j (fast method): its samples at stream lags lo..hi-1 at kernel lag lag + lead
 * (the near lags, tapered, with the reference part; then the pole table's lags) from its rows. */
RG_HOT void standing_sum_body(const rg_stream *s, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                              double *total)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags, near = k->near_lags, span = k->near_span, split = near - lead, f = 0;
    split = split < lo ? lo : split > hi ? hi : split;
    int index = standing_of(s, j), reference;
    double wr[4], taper = standing_taper(k, fabs(r->x - s->standing_x[index]), &reference, &f, wr);
    const double *rows = standing_rows_at(s, index, r), *ref_rows = k->near_reference + f * near;
    double tapered = 0.0, poles = 0.0;
    for (int64_t lag = lo; lag < hi;) { /* in runs of ring slots that do not wrap */
        int64_t slot = slot_of(s, lag), end = lag + (m - slot < hi - lag ? m - slot : hi - lag);
        const double *force = s->force + j * m + slot;
        int64_t near_end = end < split ? end : split;
        if (lag < near_end && taper > 0.0) {
            if (rows != NULL) {
                tapered += stencil_dot(force, rows + lag + lead, span, r->weights, near_end - lag);
            }
            if (reference) {
                tapered += stencil_dot(force, ref_rows + lag + lead, near, wr, near_end - lag);
            }
        }
        int64_t pole_start = lag > split ? lag : split;
        if (pole_start < end && rows != NULL) {
            poles += stencil_dot(force + (pole_start - lag), rows + pole_start + lead, span, r->weights,
                                 end - pole_start);
        }
        lag = end;
    }
    *total = taper * tapered + poles;
}

RG_DISPATCH(standing_sum, (const rg_stream *s, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                           double *total), (s, j, r, lo, hi, lead, total), s->kernel->wide)

/* K_lag, lags 0..count-1 (count <= near_span), of standing source j at receiver r into out[count]: as
 * rg_point_value below L, as the pole table from L. */
static void standing_values(const rg_stream *s, int j, const rg_point *r, int64_t count, double *out)
{
    const rg_kernel *k = s->kernel;
    int index = standing_of(s, j), reference;
    int64_t f = 0, span = k->near_span, near = k->near_lags;
    double wr[4], distance = fabs(r->x - s->standing_x[index]), taper = standing_taper(k, distance, &reference, &f, wr);
    const double *rows = standing_rows_at(s, index, r);
    for (int64_t lag = 0; lag < count; lag++) {
        const double *ref = k->near_reference + f * near + lag;
        double total = 0.0;
        if (rows != NULL) {
            total = r->weights[0] * rows[lag] + r->weights[1] * rows[span + lag] +
                    r->weights[2] * rows[2 * span + lag] + r->weights[3] * rows[3 * span + lag];
        }
        if (lag < near && reference) {
            total += wr[0] * ref[0] + wr[1] * ref[near] + wr[2] * ref[2 * near] + wr[3] * ref[3 * near];
        }
        out[lag] = lag < near ? total * taper : total;
    }
}

/* sum over stream lags lo..hi-1 of K_{lag + lead} from standing source j to standing receiver i, F_j: one dot
 * product with their kernel. */
RG_HOT void standing_pair_sum_body(const rg_stream *s, int i, int j, int64_t lo, int64_t hi, int64_t lead, double *total)
{
    int64_t m = s->kernel->n_lags, span = s->kernel->near_span;
    const double *kernel = s->standing_pairs + ((int64_t)standing_of(s, i) * s->standing + standing_of(s, j)) * span;
    rg_v4d lanes = RG_SPLAT4(0.0);
    double tail = 0.0;
    for (int64_t lag = lo; lag < hi;) { /* in runs of ring slots that do not wrap */
        int64_t slot = slot_of(s, lag), count = m - slot < hi - lag ? m - slot : hi - lag, i0 = 0;
        const double *force = s->force + j * m + slot, *column = kernel + lag + lead; /* lag + lead >= 0 */
        for (; i0 + 4 <= count; i0 += 4) {
            lanes += RG_LOAD4(force + i0) * RG_LOAD4(column + i0);
        }
        for (; i0 < count; i0++) {
            tail += force[i0] * column[i0];
        }
        lag += count;
    }
    *total = RG_SUM4(lanes) + tail;
}

RG_DISPATCH(standing_pair_sum, (const rg_stream *s, int i, int j, int64_t lo, int64_t hi, int64_t lead, double *total),
            (s, i, j, lo, hi, lead, total), s->kernel->wide)

static int is_standing(const rg_stream *s, int j)
{
    return standing_of(s, j) >= 0;
}

/* Whether receiver r (of receivers[], the first n the sources' own) is a standing source's, where it stands. */
static int is_standing_receiver(const rg_stream *s, int r, double x)
{
    return r < s->n && is_standing(s, r) && x == s->standing_x[standing_of(s, r)];
}

/* K_0 and K_1 from standing source j at receiver i (at r) into k01[2]: their kernel if i stands too, else
 * standing_values. */
static void standing_column(const rg_stream *s, int i, int j, const rg_point *r, double k01[2])
{
    if (!is_standing_receiver(s, i, r->x)) {
        standing_values(s, j, r, 2, k01);
        return;
    }
    memcpy(k01, s->standing_pairs + ((int64_t)standing_of(s, i) * s->standing + standing_of(s, j)) *
                                        s->kernel->near_span, 2 * sizeof(double));
}

/* A standing receiver's own rows (rg_stream.standing_receiver_rows). */
static const double *receiver_rows_of(const rg_stream *s, int r)
{
    const rg_kernel *k = s->kernel;
    size_t rows = (size_t)((2 * k->bays + 1) * k->nodes * k->near_span);
    return s->standing_receiver_rows + (size_t)standing_of(s, r) * rows;
}

/* sum over len lags of F taper sum_c w_c g_ref(f + c, column + l) of samples as a standing receiver sees them
 * (ring slices from the first one: force, taper, first, and weights rows `ring` apart) from the near reference
 * table (rows `stride` apart), 4 lags at a time: the lanes' columns copied whole where they share their first
 * node, else value by value; lanes past the end read the last lag's column and weigh nothing. */
RG_HOT double seen_reference_sum(const double *table, int64_t stride, int64_t column, const double *force,
                                 const double *taper, const int64_t *first, const double *weights, int64_t ring,
                                 int64_t len)
{
    rg_v4d total = RG_SPLAT4(0.0), last = RG_LOAD4(lane_masks[len % 4]);
    for (int64_t i = 0; i < len; i += 4) {
        double values[4][4];
        if (i + 4 <= len && first[i] == first[i + 1] && first[i] == first[i + 2] && first[i] == first[i + 3]) {
            for (int c = 0; c < 4; c++) {
                memcpy(values[c], table + (first[i] + c) * stride + column + i, 4 * sizeof(double));
            }
        } else {
            for (int lane = 0; lane < 4; lane++) {
                int64_t l = i + lane < len ? i + lane : len - 1;
                for (int c = 0; c < 4; c++) {
                    values[c][lane] = table[(first[l] + c) * stride + column + l];
                }
            }
        }
        rg_v4d loaded = RG_LOAD4(force + i) * RG_LOAD4(taper + i);
        if (i + 4 > len) {
            loaded *= last;
        }
        total += loaded * (RG_LOAD4(weights + i) * RG_LOAD4(values[0]) + RG_LOAD4(weights + ring + i) *
                           RG_LOAD4(values[1]) + RG_LOAD4(weights + 2 * ring + i) * RG_LOAD4(values[2]) +
                           RG_LOAD4(weights + 3 * ring + i) * RG_LOAD4(values[3]));
    }
    return RG_SUM4(total);
}

/* The support part of source j's samples in ring slots slot..slot+count-1 (kernel lags column..) at a standing
 * receiver (at r) from its own rows, in the stream's runs on one source stencil: tapered by the samples' own
 * taper (NULL: untapered, the pole table's lags). */
RG_HOT double seen_support_sum(const rg_stream *s, int j, const rg_point *r, const double *rows, int64_t slot,
                               int64_t count, int64_t column, const double *taper)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags;
    double total = 0.0;
    for (int64_t i = 0; i < count;) {
        int64_t at = j * m + slot + i, len = s->run[at] < count - i ? s->run[at] : count - i;
        int64_t offset = r->bay - s->bay[at];
        if (offset >= -k->bays && offset <= k->bays) {
            const double *block = rows + ((offset + k->bays) * k->nodes + s->first[at]) * k->near_span + column + i;
            total += run_receiver_rows(k, block, s->scaled + 4 * j * m + slot + i, taper ? taper + i : NULL, len);
        }
        i += len;
    }
    return total;
}

/* pair_sum_body for moving source j at standing receiver i (at r; fast method) from the samples as i sees them
 * (rg_stream.seen_*) and i's own rows: the near lags tapered, with the reference part; then the pole table's lags,
 * the support part alone. */
RG_HOT void seen_sum_body(const rg_stream *s, int i, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                          double *total)
{
    const rg_kernel *k = s->kernel;
    int64_t m = k->n_lags, near = k->near_lags, split = near - lead, moving = s->n - s->standing;
    split = split < lo ? lo : split > hi ? hi : split;
    int64_t seen = (int64_t)standing_of(s, i) * moving + j;
    const double *rows = receiver_rows_of(s, i);
    *total = 0.0;
    for (int64_t lag = lo; lag < hi;) { /* in runs of ring slots that do not wrap */
        int64_t slot = slot_of(s, lag), end = lag + (m - slot < hi - lag ? m - slot : hi - lag);
        int64_t near_end = end < split ? end : split, at = seen * m + slot;
        if (lag < near_end) {
            *total += seen_reference_sum(k->near_reference, near, lag + lead, s->force + j * m + slot,
                                         s->seen_taper + at, s->seen_first + at, s->seen_weights + 4 * seen * m + slot,
                                         m, near_end - lag) +
                      seen_support_sum(s, j, r, rows, slot, near_end - lag, lag + lead, s->seen_taper + at);
        }
        int64_t pole_start = lag > split ? lag : split;
        if (pole_start < end) {
            *total += seen_support_sum(s, j, r, rows, slot + (pole_start - lag), end - pole_start, pole_start + lead,
                                       NULL);
        }
        lag = end;
    }
}

RG_DISPATCH(seen_sum, (const rg_stream *s, int i, int j, const rg_point *r, int64_t lo, int64_t hi, int64_t lead,
                       double *total), (s, i, j, r, lo, hi, lead, total), s->kernel->wide)

/* K_lag (lag < L) of a moving source (at its stencil `source`) at standing receiver i (at r), from i's own rows:
 * as rg_point_value. */
static double standing_receiver_value(const rg_stream *s, int i, const rg_point *r, const rg_point *source,
                                      int64_t lag)
{
    const rg_kernel *k = s->kernel;
    double distance = fabs(r->x - source->x);
    if (!(distance <= k->influence_range)) {
        return 0.0;
    }
    double total = rg_reference_value(k, lag, distance);
    int64_t offset = r->bay - source->bay, span = k->near_span;
    if (offset >= -k->bays && offset <= k->bays) {
        const double *rows = receiver_rows_of(s, i) + ((offset + k->bays) * k->nodes + source->first) * span + lag;
        total += source->weights[0] * rows[0] + source->weights[1] * rows[span] + source->weights[2] * rows[2 * span] +
                 source->weights[3] * rows[3 * span];
    }
    return total * rg_range_taper(k, distance);
}

/* K_lag (lag < L) from moving source j (at `source`) at receiver i (at r): from a standing receiver's rows, else
 * rg_point_value. */
static double coupling_value(const rg_stream *s, int i, const rg_point *r, const rg_point *source, int64_t lag)
{
    if (is_standing_receiver(s, i, r->x)) {
        return standing_receiver_value(s, i, r, source, lag);
    }
    return rg_point_value(s->kernel, lag, r, source);
}

/* Where source j's samples at stream lags lo..hi-1 lie: the newest one's position and, once found, the least and the
 * largest (m; no samples: newest NaN, least inf, most -inf). */
typedef struct {
    int j, found;
    int64_t lo, hi;
    double newest, least, most;
} extent;

static extent source_extent(const rg_stream *s, int j, int64_t lo, int64_t hi)
{
    return (extent){j, 0, lo, hi, lo < hi ? s->position[j * s->kernel->n_lags + slot_of(s, lo)] : NAN, INFINITY,
                    -INFINITY};
}

/* The least and the largest position of the extent's samples. */
static void find_bounds(const rg_stream *s, extent *e)
{
    int64_t m = s->kernel->n_lags;
    for (int64_t lag = e->lo; lag < e->hi;) { /* in runs of ring slots that do not wrap */
        int64_t slot = slot_of(s, lag), count = m - slot < e->hi - lag ? m - slot : e->hi - lag;
        const double *position = s->position + e->j * m + slot;
        for (int64_t i = 0; i < count; i++) {
            e->least = position[i] < e->least ? position[i] : e->least;
            e->most = position[i] > e->most ? position[i] : e->most;
        }
        lag += count;
    }
    e->found = 1;
}

/* Whether a source's samples (its extent) can weigh at a receiver: one of them no farther than the reach
 * (railgreen.kernel.GreenKernel.reach). Beyond it every term of the pair is 0 exactly (the range taper, the bay
 * offsets the tables hold), so the pair is skipped: a pair beyond the range costs a comparison. The newest sample
 * within reach keeps the pair at once; else the least and the largest position decide (found once per sum). */
static int reaches(const rg_stream *s, const rg_point *r, extent *e)
{
    double reach = rg_reach(s->kernel);
    if (fabs(r->x - e->newest) <= reach) {
        return 1;
    }
    if (!e->found) {
        find_bounds(s, e);
    }
    double gap = r->x < e->least ? e->least - r->x : r->x > e->most ? r->x - e->most : 0.0;
    return gap <= reach;
}

/* out[r] = sum over sources and stream lags lo..hi-1 of K_{lag + lead}(receiver r, source) F: with the fast
 * method the kernel lags past the near tables from the poles, plus the far field seen `lead` samples later, the
 * sample at stream lag `leaving` (if >= 0) taken out of it (see far_field.py, FarField.values). */
static void evaluate_at(rg_stream *s, const double *receivers, int n_receivers, int64_t lo, int64_t hi,
                        int64_t lead, int64_t leaving, double *out)
{
    int64_t m = s->kernel->n_lags, later = far_behind(s, s->head) + lead;
    double moving_position[s->n], moving_force[s->n];
    for (int j = 0; j < s->n && leaving >= 0; j++) {
        int64_t at = j * m + slot_of(s, leaving);
        moving_position[j] = s->position[at];
        moving_force[j] = s->force[at];
    }
    const double *leaving_position = leaving >= 0 ? moving_position : NULL;
    int64_t table_hi = hi, pole_lo = hi; /* fast: kernel lags below near_span from the tables, later ones one by one */
    if (s->fast) {
        int64_t split = s->kernel->near_span - lead;
        table_hi = hi < split ? hi : split;
        pole_lo = lo > split ? lo : split;
    }
    double weight[2 * RG_MAX_POLES];
    extent extents[s->n];
    for (int j = 0; j < s->n; j++) {
        extents[j] = source_extent(s, j, lo, hi);
    }
    for (int r = 0; r < n_receivers; r++) {
        if (r < s->n && s->observers_only) {
            out[r] = 0.0;
            continue;
        }
        rg_point at_r = rg_point_at(s->kernel, receivers[r]); /* its stencil, once for all sources */
        int standing_r = is_standing_receiver(s, r, receivers[r]);
        out[r] = s->fast ? rg_far_values(&s->far, r, receivers[r], later, leaving_position, moving_force) : 0.0;
        for (int j = 0; j < s->n; j++) {
            if ((s->cross_coupling || r >= s->n || r == j) && reaches(s, &at_r, &extents[j])) {
                double total;
                if (is_standing(s, j)) {
                    if (standing_r) {
                        standing_pair_sum(s, r, j, lo, table_hi, lead, &total);
                    } else {
                        standing_sum(s, j, &at_r, lo, table_hi, lead, &total);
                    }
                } else if (standing_r) {
                    seen_sum(s, r, j, &at_r, lo, table_hi, lead, &total);
                } else {
                    pair_sum(s, j, &at_r, lo, table_hi, lead, &total);
                }
                for (int64_t lag = pole_lo; lag < hi; lag++) {
                    pole_weights(s, lag, sample_count(s, lag, (double)s->interval), (double)lead, weight);
                    int64_t at = j * m + slot_of(s, lag);
                    total += rg_far_direct(&s->far, receivers[r], s->position[at], s->force[at], weight);
                }
                out[r] += total;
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
    evaluate_at(s, receivers, s->n + s->n_obs, 0, s->fast ? near_end(s) : s->kernel->n_lags, 0, -1, out);
}

void rg_stream_previous_displacements(rg_stream *s, double *out)
{
    double contacts[s->n], receivers[s->n + s->n_obs];
    int64_t m = s->kernel->n_lags, slot = slot_of(s, 1);
    for (int j = 0; j < s->n; j++) {
        contacts[j] = s->position[j * m + slot];
    }
    receivers_with_observers(s, contacts, receivers);
    if (!s->fast) {
        evaluate_at(s, receivers, s->n + s->n_obs, 1, m, -1, -1, out);
        return;
    }
    /* one sample back, the far field's newest sample leaves it if it was at lag L at its time, now: the far field
     * is not behind and no live interval reaches past L (else all its samples were far then too) */
    int64_t end = near_end(s), leaving = far_behind(s, s->head) == 0 && end == s->kernel->near_lags ? end : -1;
    evaluate_at(s, receivers, s->n + s->n_obs, 1, leaving >= 0 ? end + 1 : end, -1, leaving, out);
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
    /* exact: kernel lags up to M - 1 (the table's); fast: the poles take kernel lag M too */
    evaluate_at(s, ahead, s->n, 1, s->fast ? near_end(s) : s->kernel->n_lags - 1, 1, -1, out);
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

void rg_stream_compliance_matrices(rg_stream *s, const double *speeds, double *c0, double *c1)
{
    int n = s->n;
    double ahead[n], now[n];
    extrapolated(s, 1, 0, speeds, ahead);
    extrapolated(s, 0, 0, speeds, now);
    rg_point ahead_at[n], now_at[n]; /* the stencils, once per contact (a pair beyond the range reads no table) */
    for (int j = 0; j < n; j++) {
        ahead_at[j] = rg_point_at(s->kernel, ahead[j]);
        now_at[j] = rg_point_at(s->kernel, now[j]);
    }
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            double k01[2] = {0.0, 0.0};
            int kept = s->cross_coupling || i == j;
            if (kept && is_standing(s, j)) { /* (where it stands, the same stencil for both) */
                standing_column(s, i, j, &ahead_at[i], k01);
            } else if (kept) {
                k01[0] = coupling_value(s, i, &ahead_at[i], &ahead_at[j], 0);
                k01[1] = coupling_value(s, i, &ahead_at[i], &now_at[j], 1);
            }
            c0[i * n + j] = k01[0];
            c1[i * n + j] = k01[1];
        }
    }
}

void rg_stream_resume_as(rg_stream *s, const rg_stream *history, int64_t head, int64_t interval)
{
    if (s != history) {
        size_t ring = (size_t)s->n * (size_t)s->kernel->n_lags * sizeof(double), pair = 2 * (size_t)s->n * sizeof(double);
        memcpy(s->force, history->force, ring);
        memcpy(s->position, history->position, ring);
        memcpy(s->inputs, history->inputs, pair);
        memcpy(s->anchor, history->anchor, pair);
    }
    rg_stream_resume(s, head, interval);
}

void rg_stream_resume(rg_stream *s, int64_t head, int64_t interval)
{
    int64_t m = s->kernel->n_lags;
    s->head = head;
    s->interval = interval;
    s->far.cross_coupling = s->cross_coupling;
    for (int j = 0; j < s->n; j++) {
        for (int64_t slot = 0; slot < m; slot++) {
            update_stencil(s, j, slot);
        }
    }
    update_runs(s);
}
