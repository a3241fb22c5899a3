/*
 * railgreen native runtime: the far field of the fast method, the C twin of core/far_field.py (FarField):
 * the samples older than the near lags as decaying pole states on track-fixed nodes, lazily scaled node
 * loads per source and bay slot, and E_q at the receiver nodes of 8 cache slots per receiver (summed over the
 * sources it sees). All of it lives in one float64 array in the order the state is serialised: tags [S][W], state
 * [S][W][J+1][Q][2], scale [Q][2], keys [R][8], cache [R][8][Q][2] (complex values as re, im). The far field is at
 * its own time: the stream moves it on every RG_FAR_BATCH samples, with the samples that crossed lag L meanwhile as
 * one batch per source (rg_far_absorb, rg_far_flush), and reads it some samples later (rg_far_values).
 */
#ifndef RAIL_FAR_H
#define RAIL_FAR_H

#include "rail_kernel.h"

#define RG_CACHE_SLOTS 8
#define RG_HELD_BEHIND 2 /* keys kept around a stencil's first key k0: k0 - 2 .. k0 + 5 (far_field.py) */
#define RG_HELD_AHEAD 5
#define RG_EMPTY (-4611686018427387904.0) /* -2^62: the tag / key of an unused slot */
#define RG_LARGEST_SCALE 1e100

typedef struct {
    const rg_kernel *kernel;
    int sources, receivers;
    int cross_coupling; /* 0: a contact's row sees only its own source (observers see all); the stream's flag, set
                         * by it at each start and resume */
    int64_t bay_slots, poles, nodes;
    double *values;  /* the whole state, serialised order */
    double *tags, *state, *scale, *keys, *cache; /* views into values */
    size_t count;    /* doubles in values */
    /* not state: the last decay's factors lambda^samples as (re, im) and turned by i (-im, re), and per receiver
     * whether its caches still wait for that decay (rg_far_begin_decay: applied with its first sample) */
    double *factor, *turned_factor;
    unsigned char *pending;
    /* not state: the batch being absorbed (rg_far_absorb), one source's, until rg_far_flush: per entry (bay slot
     * (J+1) + node) its loads [W (J+1)][Q][2] (N, unscaled), whether it is in the batch, and the batch's entries */
    double *loads, *turned_loads; /* (and the loads times i at rg_far_flush) */
    unsigned char *in_batch;
    int64_t *batch, batch_count;
    int batch_source;    /* -1: none */
    /* not state: the last `standing` sources stand still (rg_far_stand_still): their stencils (bays, first nodes,
     * weights [standing][4]: the caller's arrays, borrowed), and per bay offset and receiver node their residues
     * summed over the stencil, [standing][2B+1][J+1][Q][2]; a batch of one takes its loads unweighted on its first
     * node, spread over the stencil's nodes only in the states. Their receiver rows hold one cache, E summed over
     * their stencil (in the slot of its first node's key), which takes batches through the residues summed over
     * that stencil per bay offset and source node, seen_residues [standing][2B+1][J+1][Q][2], and from a standing
     * source through the residues summed over both stencils, pair_residues [standing][standing][Q][2] */
    int standing;
    const int64_t *standing_bay, *standing_first;
    const double *standing_weights;
    double *standing_residues, *seen_residues, *pair_residues;
} rg_far;

/* Bay slots per source: the power of two >= 2 (2B + 1). */
int64_t rg_far_bay_slots(const rg_kernel *kernel);
/* float64 values of the far state of S sources and R receivers. */
size_t rg_far_count(const rg_kernel *kernel, int sources, int receivers);
int rg_far_init(rg_far *far, const rg_kernel *kernel, int sources, int receivers, int cross_coupling);
void rg_far_free(rg_far *far);
/* The last `standing` sources stand still for good on these stencils (bay[standing], first[standing] and
 * weights[standing][4] of their positions: borrowed, they must outlive the far field): their batches go into the
 * caches as one load on their stencil's summed residues, and their receiver rows (which rg_far_values then reads
 * at those positions only) keep one cache summed over the stencil (the same values as four loads and four caches,
 * summed in another order). 0, or -1 out of memory. */
int rg_far_stand_still(rg_far *far, int standing, const int64_t *bay, const int64_t *first, const double *weights);
/* No history: zero states, empty slots. */
void rg_far_reset(rg_far *far);
/* The far field's time moves on by samples kernel steps (a whole number >= 1), in two parts: the states now, each
 * receiver's caches with the first batch it sees (rg_far_flush) or else in rg_far_settle, which must follow before
 * anything else reads or writes the far field. */
void rg_far_begin_decay(rg_far *far, double samples);
void rg_far_settle(rg_far *far);
/* Add one sample of a source: position (m), force (N), pole weights weight[Q][2] (lambda^(lag - L) at the far
 * field's time). The samples go in as a batch: one source's, into the states and the caches at rg_far_flush
 * (which a sample of another source calls first), so that each held cache takes a batch once. */
void rg_far_absorb(rg_far *far, int source, double position, double force, const double *weight);
void rg_far_flush(rg_far *far);
/* Far-field w (m) at a receiver (cache row, position m) from the sources it sees, `later` samples after the far
 * field's time (-1 .. RG_FAR_BATCH) with no sample entering: Re sum E lambda^later; with moving_position[S] and
 * moving_force[S] (else NULL), before those samples, at lag L at the far field's time, entered: (E - share). A
 * standing source's row is read where it stands (its position is not read). */
double rg_far_values(rg_far *far, int row, double position, int64_t later, const double *moving_position,
                     const double *moving_force);
/* Re sum_q weight_q C_q(receiver, source) F (m) of one sample (position m, force N) that is not in the
 * states, at a receiver position (m): the fast method's live samples older than L. */
double rg_far_direct(const rg_far *far, double receiver, double position, double force, const double *weight);
/* The kernel's table of lambda^k, [Q][2], for k a whole number in -1 .. RG_FAR_POWERS; else NULL. */
const double *rg_far_powers(const rg_far *far, double k);

#endif
