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
    size_t entries = (size_t)(far->bay_slots * far->nodes);
    far->loads = calloc(2 * entries * (size_t)(2 * far->poles), sizeof(double)); /* and the turned loads */
    far->batch = malloc(entries * sizeof(int64_t));
    far->in_batch = calloc(entries, 1);
    if (far->values == NULL || far->factor == NULL || far->pending == NULL || far->loads == NULL ||
        far->batch == NULL || far->in_batch == NULL) {
        rg_far_free(far);
        return -1;
    }
    far->turned_factor = far->factor + 2 * far->poles;
    far->turned_loads = far->loads + entries * (size_t)(2 * far->poles);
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
    free(far->loads);
    free(far->batch);
    free(far->in_batch);
    free(far->standing_residues);
    free(far->seen_residues);
    free(far->pair_residues);
    memset(far, 0, sizeof *far);
}

void rg_far_reset(rg_far *far)
{
    memset(far->values, 0, far->count * sizeof(double));
    memset(far->pending, 0, (size_t)far->receivers);
    size_t w = (size_t)far->bay_slots, s = (size_t)far->sources, r = (size_t)far->receivers;
    memset(far->loads, 0, w * (size_t)(far->nodes * 2 * far->poles) * sizeof(double));
    memset(far->in_batch, 0, w * (size_t)far->nodes);
    far->batch_count = 0;
    far->batch_source = -1;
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

const double *rg_far_powers(const rg_far *far, double k)
{
    const double *powers = far->kernel->powers;
    return k >= -1.0 && k <= (double)RG_FAR_POWERS && k == floor(k) ? powers + ((int64_t)k + 1) * 2 * far->poles : NULL;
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
    const double *tabled = rg_far_powers(far, samples);
    int keep = 1;
    for (int64_t q = 0; q < q_count; q++) {
        if (tabled != NULL) {
            memcpy(factor + 2 * q, tabled + 2 * q, 2 * sizeof(double));
        } else {
            rg_pole_power(far->kernel->poles + 2 * q, samples, factor + 2 * q);
        }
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

/* out[Q][2] += sum_a w[a] C_q(offset, p + a dp, y + a dy): residues summed over a source stencil (dp 1, dy 0) or a
 * receiver stencil (dp 0, dy 1). */
static void add_weighted_residues(const rg_far *far, int64_t offset, int64_t p, int64_t dp, int64_t y, int64_t dy,
                                  const double w[4], double *out)
{
    for (int a = 0; a < 4; a++) {
        const double *residue = residues_at(far, offset, p + a * dp, y + a * dy);
        for (int64_t q = 0; q < 2 * far->poles; q++) {
            out[q] += w[a] * residue[q];
        }
    }
}

/* The standing index of a source (-1: it moves). */
static int standing_index(const rg_far *far, int source)
{
    int index = source - (far->sources - far->standing);
    return index >= 0 ? index : -1;
}

/* The standing index of a receiver row (-1: not a standing source's: an observer's, or a moving source's). */
static int standing_row(const rg_far *far, int row)
{
    return row < far->sources ? standing_index(far, row) : -1;
}

/* The residues [Q][2] by which a load on source node p weighs in a cache at receiver node `node`, `offset` bays
 * away: index, the source's standing index (its batch's load on its first node, p), and seen, the row's (its
 * cache summed over its stencil, node its first), -1 for one that is not standing. */
static inline const double *batch_residues(const rg_far *far, int index, int seen, int64_t offset, int64_t p,
                                           int64_t node)
{
    int64_t nn = far->nodes, n2 = 2 * far->poles, offsets = 2 * far->kernel->bays + 1, o = offset + far->kernel->bays;
    if (index >= 0 && seen >= 0) { /* (the offset is theirs) */
        return far->pair_residues + ((int64_t)seen * far->standing + index) * n2;
    }
    if (index >= 0) {
        return far->standing_residues + (((int64_t)index * offsets + o) * nn + node) * n2;
    }
    if (seen >= 0) {
        return far->seen_residues + (((int64_t)seen * offsets + o) * nn + p) * n2;
    }
    return residues_at(far, offset, p, node);
}

int rg_far_stand_still(rg_far *far, int standing, const int64_t *bay, const int64_t *first, const double *weights)
{
    int64_t nn = far->nodes, n2 = 2 * far->poles, bays = far->kernel->bays, offsets = 2 * bays + 1;
    size_t summed = (size_t)(standing * offsets * nn * n2);
    far->standing_residues = calloc(summed, sizeof(double));
    far->seen_residues = calloc(summed, sizeof(double));
    far->pair_residues = calloc((size_t)(standing * standing * n2), sizeof(double));
    if (far->standing_residues == NULL || far->seen_residues == NULL || far->pair_residues == NULL) {
        return -1;
    }
    far->standing = standing;
    far->standing_bay = bay;
    far->standing_first = first;
    far->standing_weights = weights;
    for (int j = 0; j < standing; j++) {
        for (int64_t o = 0; o < offsets; o++) {
            for (int64_t node = 0; node < nn; node++) {
                size_t at = (size_t)(((j * offsets + o) * nn + node) * n2);
                add_weighted_residues(far, o - bays, first[j], 1, node, 0, weights + 4 * j,
                                      far->standing_residues + at);
                add_weighted_residues(far, o - bays, node, 0, first[j], 1, weights + 4 * j, far->seen_residues + at);
            }
        }
    }
    for (int i = 0; i < standing; i++) { /* receiver i, source j: over j's stencil, then i's */
        for (int j = 0; j < standing; j++) {
            int64_t offset = bay[i] - bay[j];
            for (int b = 0; b < 4 && offset >= -bays && offset <= bays; b++) {
                const double *w = weights + 4 * j, wb = weights[4 * i + b];
                const double both[4] = {w[0] * wb, w[1] * wb, w[2] * wb, w[3] * wb};
                add_weighted_residues(far, offset, first[j], 1, first[i] + b, 0, both,
                                      far->pair_residues + (i * standing + j) * n2);
            }
        }
    }
    return 0;
}

/* Add one sample of a source to the batch: its loads on the 4 nodes of its stencil times its pole weights (the
 * state of a bay slot that a newer bay takes over is lost, after the batch so far went in). */
RG_HOT void absorb_body(rg_far *far, int source, double position, double force, const double *weight)
{
    int64_t bay, first, q_count = far->poles, nn = far->nodes;
    double stencil[4] = {1.0, 0.0, 0.0, 0.0};
    int index = standing_index(far, source), touched = index >= 0 ? 1 : 4;
    if (far->batch_source != source) { /* a batch is one source's */
        rg_far_flush(far);
    }
    if (index >= 0) { /* its loads unweighted, on its first node (flush_body spreads them) */
        bay = far->standing_bay[index];
        first = far->standing_first[index];
    } else {
        rg_bay_stencil(far->kernel, position, &bay, &first, stencil);
    }
    int64_t slot = ((bay % far->bay_slots) + far->bay_slots) % far->bay_slots;
    double *tag = far->tags + (size_t)source * (size_t)far->bay_slots + (size_t)slot;
    if (*tag != (double)bay) {
        if (memchr(far->in_batch + slot * nn, 1, (size_t)nn) != NULL) {
            rg_far_flush(far);
        }
        *tag = (double)bay;
        memset(state_at(far, source, slot, 0), 0, (size_t)(nn * q_count * 2) * sizeof(double));
    }
    far->batch_source = source;
    for (int a = 0; a < touched; a++) {
        int64_t entry = slot * nn + first + a;
        if (!far->in_batch[entry]) {
            far->in_batch[entry] = 1;
            far->batch[far->batch_count++] = entry;
        }
        rg_v4d amount = RG_SPLAT4(force * stencil[a]);
        double *load = far->loads + entry * 2 * q_count;
        RG_EACH_LANES(2 * q_count,
                      RG_STOREN(load + q_, RG_LOADN(load + q_, full_) + amount * RG_LOADN(weight + q_, full_), full_));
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

/* Lanes q..q+3 of cache += sum over the batch's entries e of C_e load_e, value by value as cmul and then the sums:
 * with the residue (c, d) and the load (a, b), c (a, b) + d (-b, a), whose lanes are c a - d b and c b + d a
 * (turned: the loads times i, (-b, a), a sign flip: exact). */
RG_HOT void add_batch_lanes(double *cache, const double *const *residues, const double *loads, const double *turned,
                            const int64_t *entries, int64_t count, int64_t n2, int64_t q, int full)
{
    rg_v4d sum = RG_LOADN(cache + q, full);
    for (int64_t i = 0; i < count; i++) {
        rg_v4d r = RG_LOADN(residues[i] + q, full);
        int64_t at = entries[i] * n2 + q;
        sum += RG_RE4(r) * RG_LOADN(loads + at, full) + RG_IM4(r) * RG_LOADN(turned + at, full);
    }
    RG_STOREN(cache + q, sum, full);
}

/* The batch into the states (times the scale) and into the held caches of the receivers that see its source
 * (after their pending decay): E += C(offset, p, y) load at each held node y in range. A held node whose bay is
 * more than B bays from all the batch's takes nothing (skipped: its cost a comparison, the sum the same). */
RG_HOT void flush_body(rg_far *far)
{
    int source = far->batch_source, index = standing_index(far, source);
    int64_t nn = far->nodes, n2 = 2 * far->poles, bays = far->kernel->bays;
    const double unit[4] = {1.0, 0.0, 0.0, 0.0}, *spread = index >= 0 ? far->standing_weights + 4 * index : unit;
    double lowest = INFINITY, highest = -INFINITY; /* the batch's bays */
    for (int64_t i = 0; i < far->batch_count; i++) {
        int64_t entry = far->batch[i];
        double tag = far->tags[(size_t)source * (size_t)far->bay_slots + (size_t)(entry / nn)];
        lowest = tag < lowest ? tag : lowest;
        highest = tag > highest ? tag : highest;
        double *load = far->loads + entry * n2, *turned = far->turned_loads + entry * n2;
        for (int a = 0; a < (index >= 0 ? 4 : 1); a++) { /* a standing source's load over its stencil's nodes */
            double *state = state_at(far, source, entry / nn, entry % nn + a);
            for (int64_t q = 0; q < n2; q += 2) {
                double scaled[2];
                cmul(load + q, far->scale + q, scaled);
                state[q] += spread[a] * scaled[0];
                state[q + 1] += spread[a] * scaled[1];
            }
        }
        for (int64_t q = 0; q < n2; q += 2) {
            turned[q] = -load[q + 1];
            turned[q + 1] = load[q];
        }
    }
    for (int row = 0; row < far->receivers; row++) {
        if (!sees(far, row, source)) {
            continue;
        }
        int seen = standing_row(far, row);
        settle_row(far, row);
        for (int64_t s = 0; s < RG_CACHE_SLOTS; s++) {
            double key = *key_at(far, row, s);
            if (key == RG_EMPTY) {
                continue;
            }
            int64_t node_key = (int64_t)key, receiver_bay = floor_div(node_key, nn);
            if ((double)receiver_bay < lowest - (double)bays || (double)receiver_bay > highest + (double)bays) {
                continue;
            }
            int64_t node = node_key - receiver_bay * nn;
            const double *residues[far->batch_count];
            int64_t entries[far->batch_count], count = 0;
            for (int64_t i = 0; i < far->batch_count; i++) {
                int64_t entry = far->batch[i];
                int64_t offset = receiver_bay - (int64_t)far->tags[(size_t)source * (size_t)far->bay_slots +
                                                                   (size_t)(entry / nn)];
                if (offset >= -bays && offset <= bays) {
                    residues[count] = batch_residues(far, index, seen, offset, entry % nn, node);
                    entries[count++] = entry;
                }
            }
            double *cache = cache_at(far, row, s);
            if (count > 0) {
                RG_EACH_LANES(n2, add_batch_lanes(cache, residues, far->loads, far->turned_loads, entries, count, n2,
                                                  q_, full_));
            }
        }
    }
    for (int64_t i = 0; i < far->batch_count; i++) {
        far->in_batch[far->batch[i]] = 0;
        memset(far->loads + far->batch[i] * n2, 0, (size_t)n2 * sizeof(double));
    }
    far->batch_count = 0;
}

RG_DISPATCH(flush, (rg_far *far), (far), far->kernel->wide)

void rg_far_flush(rg_far *far)
{
    if (far->batch_count > 0) {
        flush(far);
    }
    far->batch_source = -1;
}

/* E of one receiver node (key) of a row from the states of the sources it sees, into cache[Q][2] (a standing
 * source's row: summed over its stencil, key its first node's). */
RG_HOT void node_value_body(const rg_far *far, int row, int64_t key, double *cache)
{
    int64_t nn = far->nodes, q_count = far->poles, bays = far->kernel->bays;
    int64_t receiver_bay = floor_div(key, nn), node = key - receiver_bay * nn;
    int seen = standing_row(far, row);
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
                add_products(cache, batch_residues(far, -1, seen, offset, p, node), state_at(far, source, slot, p),
                             2 * q_count);
            }
        }
    }
    for (int64_t q = 0; q < q_count; q++) {
        cdiv(cache + 2 * q, far->scale + 2 * q, cache + 2 * q);
    }
}

RG_DISPATCH(node_value, (const rg_far *far, int row, int64_t key, double *cache), (far, row, key, cache),
            far->kernel->wide)

/* share[Q][2] += E at a receiver node (seen: of a standing row, as batch_residues) of a sample at far lag L
 * (entering or leaving the far field). */
static void add_moving_share(const rg_far *far, int seen, int64_t receiver_bay, int64_t node, double position,
                             double force, double *share)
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
            const double *residue = batch_residues(far, -1, seen, offset, first + a, node) + 2 * q;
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

/* Re sum_q (E_q - share_q) lambda_q^k of a cache row (k in -1 .. RG_FAR_BATCH: seen k samples after its time; share
 * NULL: none, else the E of a sample that entered at its time): the lanes of E - share times (Re, -Im) lambda^k. */
RG_HOT double shifted_real_sum(const rg_far *far, const double *cache, const double *share, int64_t k)
{
    int64_t n2 = 2 * far->poles;
    if (k == 0 && share == NULL) {
        return real_sum(cache, n2);
    }
    const double *parts = far->kernel->real_parts + (k + 1) * n2;
    rg_v4d lanes = RG_SPLAT4(0.0);
    RG_EACH_LANES(n2, lanes += (RG_LOADN(cache + q_, full_) - (share ? RG_LOADN(share + q_, full_) : RG_SPLAT4(0.0))) *
                                   RG_LOADN(parts + q_, full_));
    return RG_SUM4(lanes);
}

RG_HOT void values_body(rg_far *far, int row, double position, int64_t later, const double *moving_position,
                        const double *moving_force, double *out)
{
    int64_t bay, first, q_count = far->poles, nn = far->nodes;
    int seen = standing_row(far, row), nodes = seen >= 0 ? 1 : 4; /* a standing row: one cache, over its stencil */
    double stencil[4] = {1.0, 0.0, 0.0, 0.0};
    if (seen >= 0) {
        bay = far->standing_bay[seen];
        first = far->standing_first[seen];
    } else {
        rg_bay_stencil(far->kernel, position, &bay, &first, stencil);
    }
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
    for (int a = 0; a < nodes; a++) {
        int64_t key = bay * nn + first + a, slot = ((key % RG_CACHE_SLOTS) + RG_CACHE_SLOTS) % RG_CACHE_SLOTS;
        double *stored = key_at(far, row, slot), *cache = cache_at(far, row, slot);
        if (*stored != (double)key) {
            *stored = (double)key;
            node_value(far, row, key, cache);
        }
        double share[2 * RG_MAX_POLES], *leaving = moving_position != NULL ? share : NULL;
        if (leaving != NULL) {
            memset(share, 0, (size_t)(2 * q_count) * sizeof(double));
            for (int source = 0; source < far->sources; source++) {
                if (sees(far, row, source)) {
                    add_moving_share(far, seen, bay, first + a, moving_position[source], moving_force[source],
                                     share);
                }
            }
        }
        total += stencil[a] * shifted_real_sum(far, cache, leaving, later);
    }
    *out = total;
}

RG_DISPATCH(values, (rg_far *far, int row, double position, int64_t later, const double *moving_position,
                     const double *moving_force, double *out),
            (far, row, position, later, moving_position, moving_force, out), far->kernel->wide)

double rg_far_values(rg_far *far, int row, double position, int64_t later, const double *moving_position,
                     const double *moving_force)
{
    double total;
    values(far, row, position, later, moving_position, moving_force, &total);
    return total;
}
