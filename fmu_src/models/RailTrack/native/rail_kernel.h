/*
 * railgreen native runtime: the tabulated discrete kernel K_l(x, xi) of one track (m/N per sample).
 *
 * The C twin of core/kernel.py (GreenKernel): the same file (kernel.bin, its layout in kernel.py), tables,
 * stencils and range cut, so the native and the Python runtimes give the same numbers. The file holds the
 * SVD-compressed float32 arrays and the JSON metadata (not needed here); the arrays are expanded once,
 * into a lag-innermost layout: a source stays on one stencil for many samples, so from lag to lag the
 * 16 + 4 table values it needs move through memory in sequence (2.5 cache lines a lag; a layout
 * with the receiver nodes innermost reads 6.5 and was measured 1.8x slower for 4 contacts).
 */
#ifndef RAIL_KERNEL_H
#define RAIL_KERNEL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "rail_simd.h"

#define RG_KERNEL_MAGIC "RGKERNEL"
#define RG_KERNEL_VERSION 3u
#define RG_HASH_LENGTH 64
#define RG_MAX_POLES 1024 /* far-field poles a kernel file may hold (the runtime's pole buffers are this size) */
#define RG_FAR_BATCH 8 /* the far field takes samples in every RG_FAR_BATCH samples (rail_far.h; far_field.FAR_BATCH) */
#define RG_FAR_POWERS 256 /* lambda^k tabled for k = -1 .. RG_FAR_POWERS (kernel.FAR_POWERS): decays and pole weights of
                             communication steps up to RG_FAR_POWERS - 2 RG_FAR_BATCH samples, without a libm call */
#define RG_TABLE_PADDING 4 /* zeros after each expanded table: a whole vector may be read past its last row */

typedef struct {
    int64_t n_lags;        /* M: lags 0..M-1, one per kernel dt */
    int64_t bays;          /* B: support part for bay offsets -B..B */
    int64_t nodes;         /* J+1: support nodes per bay, covering [0, d] */
    int64_t ref_nodes;     /* Jr+1: reference nodes, r = 0 .. Jr * reference_step */
    double spacing;        /* d, m */
    double dt;             /* s */
    double reference_step; /* m */
    double influence_range;/* m */
    double taper;          /* m: the kernel is tapered to zero over the last `taper` m of the range */
    double node_step;      /* d / J, m */
    int64_t n_poles;       /* Q: far-field poles */
    int64_t near_lags;     /* L: the first far-field lag */
    int64_t near_span;     /* L + RG_FAR_BATCH (at most M): the lags the fast method sums from its tables */
    int wide;              /* 1: the hot loops run on AVX2 (rail_simd.h), decided at load */
    char hash[RG_HASH_LENGTH + 1];
    double *support;       /* [2B+1][J+1 source p][J+1 receiver y][M], m/N (NULL if loaded near-only) */
    double *reference;     /* [Jr+1][M], m/N (NULL if loaded near-only) */
    double *near_support;  /* [2B+1][J+1][J+1][L]: lags 0..L-1 of support, compact (the fast method's hot data) */
    double *near_reference;/* [Jr+1][L] */
    double *pole_support;  /* [2B+1][J+1][J+1][near_span - L]: Re sum_q C_q lambda_q^(l - L), lags L.. of the far field
                            * on the support layout (the fast method's samples that wait for the far field's batch) */
    const double *table_support, *table_reference; /* support and reference, or the near ones if loaded near-only */
    int64_t table_lags;    /* their lags (and stride): M, or L */
    double *poles;         /* [Q][2]: lambda_q (re, im) per kernel dt */
    double *powers;        /* [RG_FAR_POWERS + 2][Q][2]: lambda_q^k for k = -1 .. RG_FAR_POWERS (row k + 1) */
    double *real_parts;    /* the same as (Re, -Im): Re (z lambda^k) is the lane sum of z times them */
    double *residues;      /* [2B+1][J+1 y][J+1 p][Q][2]: C_q (re, im), m/N: the file's [2B+1][p][y][Q] with the
                            * receiver node outside the source node, so the far field's reads (all or 4 source nodes
                            * at one receiver node) are contiguous */
} rg_kernel;

/* Read and expand a kernel file (near_only: the tables of lags below L alone, for the fast method); 0 on
 * success, else -1 with a reason in `error`. */
int rg_kernel_load(rg_kernel *kernel, const char *path, int near_only, char *error, size_t error_size);
/* The kernel of the file at path, shared by the instances of the process that acquire the same kernel (its hash
 * and near_only): loaded by the first, read-only, freed at the last release; a later instance's file must hold the
 * same kernel (its header is read). Up to RG_SHARED_KERNELS different kernels at once (thread-safe). NULL with the
 * reason in error if the file is unreadable, its hash is not expected_hash or the table is full. Each acquired
 * kernel is released once. */
#define RG_SHARED_KERNELS 16
const rg_kernel *rg_kernel_acquire(const char *path, const char *expected_hash, int near_only, char *error,
                                   size_t size);
void rg_kernel_release(const rg_kernel *kernel);
/* The kernels of the files folder + files[i] (folder ends with its separator) with hashes[i], i < count, acquired
 * into kernels[]: 0, or -1 with the reason in error and none of them acquired. */
int rg_kernels_acquire(const char *folder, int count, const char *const files[], const char *const hashes[],
                       int near_only, const rg_kernel *kernels[], char *error, size_t size);
void rg_kernels_release(int count, const rg_kernel *const kernels[]);
/* The kernel hash in a kernel file's header (hash[RG_HASH_LENGTH + 1]); 0 on success, else -1 with a reason. */
int rg_kernel_peek_hash(const char *path, char *hash, char *error, size_t error_size);
void rg_kernel_free(rg_kernel *kernel);

/* The 4 cubic Lagrange weights w[0..3] at s (in node units from the first node) for nodes 0..3; s may be
 * a double or a vector of doubles. */
#define LAGRANGE_WEIGHTS(s, w)                         \
    do {                                               \
        (w)[0] = -((s) - 1) * ((s) - 2) * ((s) - 3) / 6; \
        (w)[1] = (s) * ((s) - 2) * ((s) - 3) / 2;        \
        (w)[2] = -(s) * ((s) - 1) * ((s) - 3) / 2;       \
        (w)[3] = (s) * ((s) - 1) * ((s) - 2) / 6;        \
    } while (0)

/* First node (0..last-3) of the 4-node stencil for coordinate u in node units: clip(floor(u) - 1, 0, last - 3)
 * as in kernel.py. Truncation gives the same after the clip (it differs from floor only for negative u,
 * which clips to 0 either way) and, unlike floor() on baseline x86-64, needs no library call; u is
 * bounded first so that the conversion is defined. */
static inline int64_t rg_stencil_first(double u, int64_t last)
{
    double bounded = u > (double)(last + 2) ? (double)(last + 2) : (u >= -2.0 ? u : -2.0); /* NaN: -2 */
    int64_t f = (int64_t)bounded - 1;
    return f < 0 ? 0 : (f > last - 3 ? last - 3 : f);
}

/* First node and the 4 cubic Lagrange weights for coordinate u in node units. */
static inline void rg_stencil(double u, int64_t last, int64_t *first, double w[4])
{
    int64_t f = rg_stencil_first(u, last);
    double s = u - (double)f;
    LAGRANGE_WEIGHTS(s, w);
    *first = f;
}

/* Bay index, first node and weights of position x (m) in its bay (the bay of x is [(b-1/2) d, (b+1/2) d]). */
void rg_bay_stencil(const rg_kernel *kernel, double x, int64_t *bay, int64_t *first, double weights[4]);

/* Reference part g_ref(distance, lag) (m/N), zero beyond its table. */
static inline double rg_reference_value(const rg_kernel *k, int64_t lag, double distance)
{
    if (!(distance <= (double)(k->ref_nodes - 1) * k->reference_step)) {
        return 0.0;
    }
    int64_t r0, m = k->table_lags;
    double wr[4];
    rg_stencil(distance / k->reference_step, k->ref_nodes - 1, &r0, wr);
    const double *column = k->table_reference + r0 * m + lag;
    return wr[0] * column[0] + wr[1] * column[m] + wr[2] * column[2 * m] + wr[3] * column[3 * m];
}

/* The range taper at distance (m): 1, a quintic smoothstep over the last `taper` m of the range, 0 beyond
 * (railgreen.kernel.range_taper, the same operations). */
static inline double rg_range_taper(const rg_kernel *k, double distance)
{
    double beyond = distance - (k->influence_range - k->taper);
    if (beyond <= 0.0) { /* phase <= 0, without the division */
        return 1.0;
    }
    double phase = beyond / k->taper;
    double s = phase < 1.0 ? phase : 1.0;
    return 1.0 - s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
}

/* K_lag(x, xi), m/N: support part from stencils + reference part, tapered to zero at the influence range.
 * offset = receiver bay - source bay; p0/wp the source's stencil, y0/wy the receiver's. */
static inline double rg_kernel_value(const rg_kernel *k, int64_t lag, int64_t offset, int64_t p0, const double wp[4],
                                     int64_t y0, const double wy[4], double distance)
{
    if (!(distance <= k->influence_range)) {
        return 0.0;
    }
    int64_t m = k->table_lags, nn = k->nodes;
    double total = rg_reference_value(k, lag, distance);
    if (offset >= -k->bays && offset <= k->bays) {
        const double *block = k->table_support + (((offset + k->bays) * nn + p0) * nn + y0) * m + lag;
        for (int a = 0; a < 4; a++) {
            const double *row = block + a * nn * m;
            total += wp[a] * (wy[0] * row[0] + wy[1] * row[m] + wy[2] * row[2 * m] + wy[3] * row[3 * m]);
        }
    }
    return total * rg_range_taper(k, distance);
}

/* The reach (m): a source sample farther from a receiver weighs nothing there, max(range, (B + 2) d)
 * (railgreen.kernel.GreenKernel.reach). */
static inline double rg_reach(const rg_kernel *k)
{
    double bays = (double)(k->bays + 2) * k->spacing;
    return k->influence_range > bays ? k->influence_range : bays;
}

/* A position (m) and its stencil (rg_bay_stencil): a receiver's or a source's. */
typedef struct {
    double x;
    int64_t bay, first;
    double weights[4];
} rg_point;

static inline rg_point rg_point_at(const rg_kernel *k, double x)
{
    rg_point point = {.x = x};
    rg_bay_stencil(k, x, &point.bay, &point.first, point.weights);
    return point;
}

/* K_lag(receiver, source), m/N, from their stencils (0 beyond the range, the tables unread). */
static inline double rg_point_value(const rg_kernel *k, int64_t lag, const rg_point *receiver, const rg_point *source)
{
    return rg_kernel_value(k, lag, receiver->bay - source->bay, source->first, source->weights, receiver->first,
                           receiver->weights, fabs(receiver->x - source->x));
}

/* K_lag(x, xi) from positions, m/N. */
double rg_kernel_evaluate(const rg_kernel *kernel, double x, double xi, int64_t lag);
/* lambda^samples (re, im) of a pole (re, im) into power[2]. */
void rg_pole_power(const double *pole, double samples, double *power);

#endif
