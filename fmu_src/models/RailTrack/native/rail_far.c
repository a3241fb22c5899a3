/* railgreen native runtime: the far field of the fast method (see rail_far.h and core/far_field.py). */
#include "rail_far.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Complex arithmetic on (re, im) pairs, written out as numpy computes it. */
static inline void cmul(const double *a, const double *b, double *out)
{
    double re = a[0] * b[0] - a[1] * b[1], im = a[0] * b[1] + a[1] * b[0];
    out[0] = re;
    out[1] = im;
}

static inline void cdiv(const double *a, const double *b, double *out)
{
    double denominator = b[0] * b[0] + b[1] * b[1];
    double re = (a[0] * b[0] + a[1] * b[1]) / denominator, im = (a[1] * b[0] - a[0] * b[1]) / denominator;
    out[0] = re;
    out[1] = im;
}

static int64_t floor_div(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;
}

int64_t rg_far_bay_slots(const rg_kernel *kernel)
{
    int64_t wanted = 2 * (2 * kernel->bays + 1), slots = 1;
    while (slots < wanted) {
        slots *= 2;
    }
    return slots;
}

size_t rg_far_count(const rg_kernel *kernel, int sources, int receivers)
{
    size_t w = (size_t)rg_far_bay_slots(kernel), q = (size_t)kernel->n_poles, s = (size_t)sources;
    size_t r = (size_t)receivers;
    return s * w + s * w * (size_t)kernel->nodes * q * 2 + 2 * q + r * RG_CACHE_SLOTS + r * RG_CACHE_SLOTS * q * 2;
}

int rg_far_init(rg_far *far, const rg_kernel *kernel, int sources, int receivers, int cross_coupling)
{
    memset(far, 0, sizeof *far);
    far->kernel = kernel;
    far->sources = sources;
    far->receivers = receivers;
    far->cross_coupling = cross_coupling;
    far->bay_slots = rg_far_bay_slots(kernel);
    far->poles = kernel->n_poles;
    far->nodes = kernel->nodes;
    far->count = rg_far_count(kernel, sources, receivers);
    far->values = malloc(far->count * sizeof(double));
    far->factor = malloc((size_t)(4 * far->poles) * sizeof(double));
    far->pending = calloc((size_t)receivers + 1, 1);
    if (far->values == NULL || far->factor == NULL || far->pending == NULL) {
        rg_far_free(far);
        return -1;
    }
    far->turned_factor = far->factor + 2 * far->poles;
    size_t w = (size_t)far->bay_slots, q = (size_t)far->poles, s = (size_t)sources;
    far->tags = far->values;
    far->state = far->tags + s * w;
    far->scale = far->state + s * w * (size_t)far->nodes * q * 2;
    far->keys = far->scale + 2 * q;
    far->cache = far->keys + (size_t)receivers * RG_CACHE_SLOTS;
    rg_far_reset(far);
    return 0;
}

void rg_far_free(rg_far *far)
{
    free(far->values);
    free(far->factor);
    free(far->pending);
    far->values = NULL;
    far->factor = far->turned_factor = NULL;
    far->pending = NULL;
}

void rg_far_reset(rg_far *far)
{
    memset(far->values, 0, far->count * sizeof(double));
    memset(far->pending, 0, (size_t)far->receivers);
    size_t w = (size_t)far->bay_slots, s = (size_t)far->sources, r = (size_t)far->receivers;
    for (size_t i = 0; i < s * w; i++) {
        far->tags[i] = RG_EMPTY;
    }
    for (int64_t q = 0; q < far->poles; q++) {
        far->scale[2 * q] = 1.0;
    }
    for (size_t i = 0; i < r * RG_CACHE_SLOTS; i++) {
        far->keys[i] = RG_EMPTY;
    }
}

void rg_pole_power(const double *pole, double samples, double *power)
{
    if (samples == 0.0 || samples == 1.0) { /* the step's own cases, without a library call */
        power[0] = samples == 0.0 ? 1.0 : pole[0];
        power[1] = samples == 0.0 ? 0.0 : pole[1];
        return;
    }
    double radius = hypot(pole[0], pole[1]), angle = atan2(pole[1], pole[0]);
    double magnitude = exp(samples * log(radius)), turn = fmod(samples * angle, 2.0 * 3.14159265358979323846);
    power[0] = magnitude * cos(turn);
    power[1] = magnitude * sin(turn);
}

/* cache[n2] (Q (re, im) pairs) times the factors, value by value as cmul: (a + ib)(c + id) = a (c, d) + b (-d, c),
 * whose lanes are a c + b (-d) = a c - b d and a d + b c exactly (turned: the factors' (-d, c)). */
RG_HOT void decay_lanes(double *cache, const double *factor, const double *turned, int full)
{
    rg_v4d c = RG_LOADN(cache, full);
    RG_STOREN(cache, RG_RE4(c) * RG_LOADN(factor, full) + RG_IM4(c) * RG_LOADN(turned, full), full);
}

RG_HOT void decay_values(double *cache, const double *factor, const double *turned, int64_t n2)
{
    RG_EACH_LANES(n2, decay_lanes(cache + q_, factor + q_, turned + q_, full_));
}

void rg_far_begin_decay(rg_far *far, double samples)
{
    rg_far_settle(far); /* a decay still pending first */
    int64_t q_count = far->poles;
    double *factor = far->factor, scale[2 * RG_MAX_POLES];
    int keep = 1;
    for (int64_t q = 0; q < q_count; q++) {
        rg_pole_power(far->kernel->poles + 2 * q, samples, factor + 2 * q);
        far->turned_factor[2 * q] = -factor[2 * q + 1];
        far->turned_factor[2 * q + 1] = factor[2 * q];
        cdiv(far->scale + 2 * q, factor + 2 * q, scale + 2 * q);
        double squared = scale[2 * q] * scale[2 * q] + scale[2 * q + 1] * scale[2 * q + 1];
        keep = keep && squared <= RG_LARGEST_SCALE * RG_LARGEST_SCALE; /* false for inf and NaN too */
    }
    memset(far->pending, 1, (size_t)far->receivers);
    if (keep) {
        memcpy(far->scale, scale, (size_t)(2 * q_count) * sizeof(double));
        return;
    }
    double rescale[2 * RG_MAX_POLES];
    for (int64_t q = 0; q < q_count; q++) {
        cdiv(factor + 2 * q, far->scale + 2 * q, rescale + 2 * q);
    }
    size_t rows = (size_t)far->sources * (size_t)far->bay_slots * (size_t)far->nodes;
    for (size_t e = 0; e < rows; e++) {
        double *state = far->state + e * (size_t)q_count * 2;
        for (int64_t q = 0; q < q_count; q++) {
            cmul(state + 2 * q, rescale + 2 * q, state + 2 * q);
        }
    }
    for (int64_t q = 0; q < q_count; q++) {
        far->scale[2 * q] = 1.0;
        far->scale[2 * q + 1] = 0.0;
    }
}

/* The pending decay of one receiver's caches (held keys; empty slots hold zeros). */
RG_HOT void settle_row_body(rg_far *far, int row)
{
    if (!far->pending[row]) {
        return;
    }
    far->pending[row] = 0;
    int64_t n2 = 2 * far->poles;
    for (size_t e = (size_t)row * RG_CACHE_SLOTS; e < (size_t)(row + 1) * RG_CACHE_SLOTS; e++) {
        if (far->keys[e] != RG_EMPTY) {
            decay_values(far->cache + e * (size_t)n2, far->factor, far->turned_factor, n2);
        }
    }
}

RG_DISPATCH(settle_row, (rg_far *far, int row), (far, row), far->kernel->wide)

void rg_far_settle(rg_far *far)
{
    for (int row = 0; row < far->receivers; row++) {
        settle_row(far, row);
    }
}

/* 1 if receiver row sees the source: with cross coupling every row, else a contact only its own (observers all). */
static int sees(const rg_far *far, int row, int source)
{
    return far->cross_coupling || row >= far->sources || row == source;
}

void rg_far_decay(rg_far *far, double samples)
{
    rg_far_begin_decay(far, samples);
    rg_far_settle(far);
}

/* The residues C_q(offset, p, y) (offset in -B..B): Q (re, im) pairs. */
static inline const double *residues_at(const rg_far *far, int64_t offset, int64_t p, int64_t y)
{
    int64_t nn = far->nodes;
    return far->kernel->residues + ((((offset + far->kernel->bays) * nn + y) * nn + p) * far->poles) * 2;
}

static double *cache_at(const rg_far *far, int row, int64_t slot)
{
    return far->cache + (((size_t)row * RG_CACHE_SLOTS + (size_t)slot) * (size_t)far->poles) * 2;
}

static double *key_at(const rg_far *far, int row, int64_t slot)
{
    return far->keys + (size_t)row * RG_CACHE_SLOTS + (size_t)slot;
}

static double *state_at(const rg_far *far, int source, int64_t slot, int64_t p)
{
    return far->state + ((((size_t)source * (size_t)far->bay_slots + (size_t)slot) * (size_t)far->nodes +
                          (size_t)p) * (size_t)far->poles) * 2;
}

/* Lanes q..q+3 (two poles; full = 0: the last pole alone) of cache += sum_a amounts_a r_a (the sample's share at a
 * receiver node, summed in a's order), after the step's decay cache * factor if `decaying`: the numbers of
 * decay_lanes and then the sum, in one pass. */
RG_HOT void add_sample_lanes(double *cache, const double amounts[4], const double *const r[4], int64_t q,
                             const double *factor, const double *turned, int decaying, int full)
{
    rg_v4d sum = RG_SPLAT4(amounts[0]) * RG_LOADN(r[0] + q, full) + RG_SPLAT4(amounts[1]) * RG_LOADN(r[1] + q, full) +
                 RG_SPLAT4(amounts[2]) * RG_LOADN(r[2] + q, full) + RG_SPLAT4(amounts[3]) * RG_LOADN(r[3] + q, full);
    rg_v4d c = RG_LOADN(cache + q, full);
    if (decaying) {
        c = RG_RE4(c) * RG_LOADN(factor + q, full) + RG_IM4(c) * RG_LOADN(turned + q, full);
    }
    RG_STOREN(cache + q, c + sum, full);
}

RG_HOT void add_sample_with(double *cache, const double amounts[4], const double *const r[4], const double *factor,
                            const double *turned, int decaying, int64_t n2)
{
    RG_EACH_LANES(n2, add_sample_lanes(cache, amounts, r, q_, factor, turned, decaying, full_));
}

/* cache += the sample's share (residue rows r, the source nodes' amounts), after the step's decay if factor is not
 * NULL. */
RG_HOT void add_sample(double *cache, const double amounts[4], const double *const r[4], const double *factor,
                       const double *turned, int64_t n2)
{
    if (factor != NULL) {
        add_sample_with(cache, amounts, r, factor, turned, 1, n2);
    } else {
        add_sample_with(cache, amounts, r, factor, turned, 0, n2);
    }
}

RG_HOT void absorb_body(rg_far *far, int source, double position, double force, const double *weight)
{
    int64_t bay, first, q_count = far->poles, nn = far->nodes, bays = far->kernel->bays;
    double stencil[4];
    rg_bay_stencil(far->kernel, position, &bay, &first, stencil);
    int64_t slot = ((bay % far->bay_slots) + far->bay_slots) % far->bay_slots;
    double *tag = far->tags + (size_t)source * (size_t)far->bay_slots + (size_t)slot;
    if (*tag != (double)bay) {
        *tag = (double)bay;
        memset(state_at(far, source, slot, 0), 0, (size_t)(nn * q_count * 2) * sizeof(double));
    }
    double amounts[4], scaled_weight[2 * RG_MAX_POLES];
    int unit = 1; /* weight 1 for every pole: a sample entering at lag L, the common case */
    for (int64_t q = 0; q < q_count; q++) {
        cmul(weight + 2 * q, far->scale + 2 * q, scaled_weight + 2 * q);
        unit = unit && weight[2 * q] == 1.0 && weight[2 * q + 1] == 0.0;
    }
    for (int a = 0; a < 4; a++) {
        amounts[a] = force * stencil[a];
        double *state = state_at(far, source, slot, first + a);
        for (int64_t q = 0; q < 2 * q_count; q++) {
            state[q] += amounts[a] * scaled_weight[q];
        }
    }
    for (int row = 0; row < far->receivers; row++) {
        if (!sees(far, row, source)) {
            continue;
        }
        int decaying = far->pending[row]; /* the step's decay goes with the row's first sample of the step */
        if (decaying && !unit) {
            settle_row(far, row);
            decaying = 0;
        }
        far->pending[row] = 0;
        for (int64_t s = 0; s < RG_CACHE_SLOTS; s++) {
            double key = *key_at(far, row, s);
            if (key == RG_EMPTY) {
                continue;
            }
            double *cache = cache_at(far, row, s);
            int64_t node_key = (int64_t)key, receiver_bay = floor_div(node_key, nn), offset = receiver_bay - bay;
            if (offset < -bays || offset > bays) {
                if (decaying) {
                    decay_values(cache, far->factor, far->turned_factor, 2 * q_count);
                }
                continue;
            }
            int64_t node = node_key - receiver_bay * nn;
            const double *r0 = residues_at(far, offset, first, node), *r1 = residues_at(far, offset, first + 1, node);
            const double *r2 = residues_at(far, offset, first + 2, node), *r3 = residues_at(far, offset, first + 3, node);
            if (unit) {
                const double *rows[4] = {r0, r1, r2, r3};
                add_sample(cache, amounts, rows, decaying ? far->factor : NULL, far->turned_factor, 2 * q_count);
                continue;
            }
            for (int64_t q = 0; q < q_count; q++) {
                double product[2], sum[2];
                for (int c = 0; c < 2; c++) {
                    sum[c] = amounts[0] * r0[2 * q + c] + amounts[1] * r1[2 * q + c] + amounts[2] * r2[2 * q + c] +
                             amounts[3] * r3[2 * q + c];
                }
                cmul(sum, weight + 2 * q, product);
                cache[2 * q] += product[0];
                cache[2 * q + 1] += product[1];
            }
        }
    }
}

RG_DISPATCH(absorb, (rg_far *far, int source, double position, double force, const double *weight),
            (far, source, position, force, weight), far->kernel->wide)

void rg_far_absorb(rg_far *far, int source, double position, double force, const double *weight)
{
    absorb(far, source, position, force, weight);
}

/* cache += residue * state, value by value as cmul and then the sum: with the residue (c, d) and the state
 * (a, b), a (c, d) + b (-d, c), whose lanes are a c - b d and a d + b c as cmul's c a - d b and c b + d a
 * (-d: a sign flip, exact). */
RG_HOT void add_products_lanes(double *cache, const double *residue, const double *state, int full)
{
    rg_v4d s = RG_LOADN(state, full), r = RG_LOADN(residue, full), turned = {-r[1], r[0], -r[3], r[2]};
    RG_STOREN(cache, RG_LOADN(cache, full) + (RG_RE4(s) * r + RG_IM4(s) * turned), full);
}

RG_HOT void add_products(double *cache, const double *residue, const double *state, int64_t n2)
{
    RG_EACH_LANES(n2, add_products_lanes(cache + q_, residue + q_, state + q_, full_));
}

/* E of one receiver node (key) of a row from the states of the sources it sees, into cache[Q][2]. */
RG_HOT void node_value_body(const rg_far *far, int row, int64_t key, double *cache)
{
    int64_t nn = far->nodes, q_count = far->poles, bays = far->kernel->bays;
    int64_t receiver_bay = floor_div(key, nn), node = key - receiver_bay * nn;
    memset(cache, 0, (size_t)(2 * q_count) * sizeof(double));
    for (int source = 0; source < far->sources; source++) {
        if (!sees(far, row, source)) {
            continue;
        }
        for (int64_t slot = 0; slot < far->bay_slots; slot++) {
            double tag = far->tags[(size_t)source * (size_t)far->bay_slots + (size_t)slot];
            if (tag == RG_EMPTY) {
                continue;
            }
            int64_t offset = receiver_bay - (int64_t)tag;
            if (offset < -bays || offset > bays) {
                continue;
            }
            for (int64_t p = 0; p < nn; p++) {
                add_products(cache, residues_at(far, offset, p, node), state_at(far, source, slot, p), 2 * q_count);
            }
        }
    }
    for (int64_t q = 0; q < q_count; q++) {
        cdiv(cache + 2 * q, far->scale + 2 * q, cache + 2 * q);
    }
}

RG_DISPATCH(node_value, (const rg_far *far, int row, int64_t key, double *cache), (far, row, key, cache),
            far->kernel->wide)

/* share[Q][2] += E at a receiver node of a sample at far lag L (entering or leaving the far field). */
static void add_moving_share(const rg_far *far, int64_t receiver_bay, int64_t node, double position, double force,
                             double *share)
{
    int64_t bay, first, q_count = far->poles, bays = far->kernel->bays;
    double stencil[4];
    rg_bay_stencil(far->kernel, position, &bay, &first, stencil);
    int64_t offset = receiver_bay - bay;
    if (offset < -bays || offset > bays) {
        return;
    }
    for (int64_t q = 0; q < q_count; q++) {
        for (int a = 0; a < 4; a++) {
            const double *residue = residues_at(far, offset, first + a, node) + 2 * q;
            double amount = stencil[a] * force;
            share[2 * q] += amount * residue[0];
            share[2 * q + 1] += amount * residue[1];
        }
    }
}

double rg_far_direct(const rg_far *far, double receiver, double position, double force, const double *weight)
{
    int64_t bay_r, y0, bay, p0, q_count = far->poles, bays = far->kernel->bays;
    double wy[4], wp[4];
    rg_bay_stencil(far->kernel, receiver, &bay_r, &y0, wy);
    rg_bay_stencil(far->kernel, position, &bay, &p0, wp);
    int64_t offset = bay_r - bay;
    if (offset < -bays || offset > bays) {
        return 0.0;
    }
    double total = 0.0;
    for (int64_t q = 0; q < q_count; q++) {
        double sum[2] = {0.0, 0.0};
        for (int a = 0; a < 4; a++) {
            for (int b = 0; b < 4; b++) {
                const double *residue = residues_at(far, offset, p0 + a, y0 + b) + 2 * q;
                sum[0] += wp[a] * wy[b] * residue[0];
                sum[1] += wp[a] * wy[b] * residue[1];
            }
        }
        total += weight[2 * q] * sum[0] - weight[2 * q + 1] * sum[1];
    }
    return total * force;
}

/* The sum of the real parts of a row of n2 / 2 complex values, two at a time. */
RG_HOT double real_sum(const double *values, int64_t n2)
{
    rg_v4d lanes = RG_SPLAT4(0.0);
    RG_EACH_LANES(n2, lanes += RG_LOADN(values + q_, full_));
    return lanes[0] + lanes[2];
}

/* Re sum_q E_q of a cache row seen `shift` samples later: 0 the row itself, 1 E lambda (no sample entering), -1
 * (E - share) / lambda (before the sample whose E is `share` entered). */
RG_HOT double shifted_real_sum(const rg_far *far, const double *cache, const double *share, int shift)
{
    if (shift == 0) {
        return real_sum(cache, 2 * far->poles);
    }
    double sum = 0.0;
    for (int64_t q = 0; q < far->poles; q++) {
        double value[2] = {cache[2 * q], cache[2 * q + 1]};
        if (shift == 1) {
            cmul(value, far->kernel->poles + 2 * q, value);
        } else {
            double reduced[2] = {value[0] - share[2 * q], value[1] - share[2 * q + 1]};
            cdiv(reduced, far->kernel->poles + 2 * q, value);
        }
        sum += value[0];
    }
    return sum;
}

RG_HOT void values_body(rg_far *far, int row, double position, int shift, const double *moving_position,
                        const double *moving_force, double *out)
{
    int64_t bay, first, q_count = far->poles, nn = far->nodes;
    double stencil[4];
    rg_bay_stencil(far->kernel, position, &bay, &first, stencil);
    int64_t first_key = bay * nn + first;
    rg_far_settle(far);
    for (int64_t slot = 0; slot < RG_CACHE_SLOTS; slot++) { /* drop the keys a moving receiver left */
        double *held = key_at(far, row, slot);
        if (*held != RG_EMPTY && (*held < (double)(first_key - RG_HELD_BEHIND) ||
                                  *held > (double)(first_key + RG_HELD_AHEAD))) {
            *held = RG_EMPTY;
            memset(cache_at(far, row, slot), 0, (size_t)(2 * q_count) * sizeof(double));
        }
    }
    double total = 0.0;
    for (int a = 0; a < 4; a++) {
        int64_t key = bay * nn + first + a, slot = ((key % RG_CACHE_SLOTS) + RG_CACHE_SLOTS) % RG_CACHE_SLOTS;
        double *stored = key_at(far, row, slot), *cache = cache_at(far, row, slot);
        if (*stored != (double)key) {
            *stored = (double)key;
            node_value(far, row, key, cache);
        }
        double share[2 * RG_MAX_POLES];
        if (shift == -1) {
            memset(share, 0, (size_t)(2 * q_count) * sizeof(double));
            for (int source = 0; source < far->sources; source++) {
                if (sees(far, row, source)) {
                    add_moving_share(far, bay, first + a, moving_position[source], moving_force[source], share);
                }
            }
        }
        total += stencil[a] * shifted_real_sum(far, cache, share, shift);
    }
    *out = total;
}

RG_DISPATCH(values, (rg_far *far, int row, double position, int shift, const double *moving_position,
                     const double *moving_force, double *out),
            (far, row, position, shift, moving_position, moving_force, out), far->kernel->wide)

double rg_far_values(rg_far *far, int row, double position, int shift, const double *moving_position,
                     const double *moving_force)
{
    double total;
    values(far, row, position, shift, moving_position, moving_force, &total);
    return total;
}
