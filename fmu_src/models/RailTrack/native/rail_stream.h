/*
 * railgreen native runtime: streaming convolution (eq. 6) for N moving contacts and fixed observers.
 *
 * The C twin of core/streaming.py (RailStream), with the same time discretisation: samples every
 * kernel dt, forces and positions linear between communication points (the newest interval stays
 * live until the next step), trapezoidal weights with the static tail in the last lag; and the same
 * two methods: exact (all M lags) or fast (the near lags, the older samples in the far field, rail_far.h).
 */
#ifndef RAIL_STREAM_H
#define RAIL_STREAM_H

#include "rail_far.h"
#include "rail_kernel.h"

#define RG_STEP_TOLERANCE 1e-9  /* relative tolerance on "a step is an integer multiple of dt" */
#define RG_LONGEST_RAMP 9007199254740992.0  /* 2^53 samples: a longer step ramps its inputs as over 2^53 */

typedef struct {
    const rg_kernel *kernel;
    int n;                 /* contacts */
    int n_obs;             /* fixed observers */
    int cross_coupling;    /* 0: a contact sees only its own force */
    double *observers;     /* [n_obs], m */
    double *force;         /* ring [n][M], N */
    double *position;      /* ring [n][M], m */
    int64_t *bay;          /* ring [n][M]: source stencil of each sample: bay, first node, */
    int64_t *first;        /* ring [n][M] */
    int64_t *run;          /* ring [n][M]: samples on that stencil from each slot on toward older lags (to the ring's end) */
    double *scaled;        /* ring [n][4][M]: and force x weights, per weight contiguous in lag */
    int64_t head;          /* ring slot of lag 0 (the current time); lag l sits in slot head + l */
    int64_t interval;      /* samples since the last communication point (at most RG_LONGEST_RAMP) */
    double *inputs;        /* [2][n]: current (force, position) */
    double *anchor;        /* [2][n]: (force, position) at the last communication point */
    int fast;              /* 1: the fast method (far field in `far`), 0: exact */
    rg_far far;            /* receivers: the contacts, then the observers */
    int observers_only;    /* 1: its values at the contacts are never read (a quantity stream's): not evaluated, 0 */
    int standing;          /* the last `standing` sources stand still (rg_stream_stand_still; fast method only) */
    double *standing_x;    /* [standing]: where they stand, m */
    int64_t *standing_bay, *standing_first; /* [standing]: their stencils' bays and first nodes */
    double *standing_weights;               /* [standing][4]: and weights */
    double *standing_rows; /* [standing][2B+1][J+1][near_span]: their support rows (rg_stream_stand_still) */
    double *standing_receiver_rows; /* [standing][2B+1][J+1][near_span] (+ padding): the same, seen from them */
    double *standing_pairs;         /* [standing][standing][near_span]: the kernel from one to another */
    /* and the moving sources' samples as each standing receiver sees them (not in an observers_only stream), rings
     * [standing][n - standing][M] (+ padding) in the slots of position's: the range taper at their distance, the
     * first node of the reference table's stencil there and its weights ([..][4][M], per weight contiguous in lag;
     * 0 beyond the table), computed once per sample (update_stencil) instead of once per lag and evaluation */
    double *seen_taper, *seen_weights;
    int64_t *seen_first;
} rg_stream;

/* Allocate a stream for n contacts and the observers (m); 0 on success. */
int rg_stream_init(rg_stream *s, const rg_kernel *kernel, int n, int n_obs, const double *observers,
                   int cross_coupling, int fast);
void rg_stream_free(rg_stream *s);
/* The last `standing` sources stand still at positions (m) for good (their samples' positions must stay these),
 * and receivers 0..n-1 at their positions are theirs: with the fast method their near lags are summed from tables
 * of their own, the kernel's support rows summed over their stencil for every bay offset and node of the other
 * end (the near lags, then the pole table's), as sources and as receivers, and from one to another the kernel
 * itself; a pair then costs a few dot products over lags (one between two of them) instead of a stencil per lag,
 * and a moving source's samples keep their reference stencil at each of them (rg_stream.seen_*). The same kernel
 * values, summed in another order. 0, or -1 out of memory. */
int rg_stream_stand_still(rg_stream *s, int standing, const double *positions);

/* Reset the history: the forces (N) have acted for ever at the positions (m) (static) or never (rail at
 * rest); with speeds (m/s, may be NULL) they have moved at those speeds up to the positions. */
void rg_stream_start(rg_stream *s, const double *forces, const double *positions, int is_static, const double *speeds);
/* New inputs at the current time (they also shape the live samples of the last interval). */
void rg_stream_set_inputs(rg_stream *s, const double *forces, const double *positions);
/* Kernel samples in a communication step of step_size s: a whole number >= 1 (a double, any size) and 0,
 * or -1 with the reason in why[size] (the text of railgreen.streaming.step_samples). */
int rg_step_samples(double step_size, double dt, double *samples, char *why, size_t size);
/* A model's step preamble (railgreen.railtrack.samples_of_step): refused first for a value not taken since the
 * last step (pending: its message, then cleared), then as rg_step_samples; 0 or -1 with the reason in why. */
int rg_samples_of_step(char *pending, double current_time, double step_size, double dt, double *samples, char *why,
                       size_t size);
/* The speed (m/s) at which a contact moves within a step (railgreen.railtrack.contact_speed): v, or where v = 0
 * the speed over the last step, (x - previous_x) / previous_step, from the positions (m) at the current and the
 * previous communication point and the step between them (s; 0: no step yet, no speed). */
double rg_contact_speed(double v, double x, double previous_x, double previous_step);
/* The shortest %g text of value that reads back exactly (as railgreen.streaming.format_real). */
typedef struct {
    char text[32];
} rg_real_text;
rg_real_text rg_format_real(double value);
/* Commit the live interval and move time on by n_samples kernel steps (as rg_step_samples gives them). */
void rg_stream_advance(rg_stream *s, double n_samples);

/* w (m) at the contacts' current positions, then at the observers: out[n + n_obs]. */
void rg_stream_displacements(rg_stream *s, double *out);
/* w one sample before now at the positions of then, without the current sample: out[n + n_obs]. */
void rg_stream_previous_displacements(rg_stream *s, double *out);
/* Displacement at the contacts one sample ahead from stream lags >= 1 (see streaming.py): out[n].
 * speeds (m/s) may be NULL (extrapolate from the last two known samples). */
void rg_stream_predicted(rg_stream *s, int64_t known_lag, const double *speeds, double *out);
/* Kernel weights (m/N) of each contact's own force at lags 0 and 1, one sample ahead. */
void rg_stream_compliances(rg_stream *s, int64_t known_lag, const double *speeds, double *c0, double *c1);

/* (C0, C1), row-major [n][n] m/N: the kernel weights of contact j's force at lags 0 and 1 at contact i one
 * sample ahead (off-diagonals 0 without cross coupling): w(t + dt) = predicted + C1 F(t) + C0 F(t + dt). */
void rg_stream_compliance_matrices(rg_stream *s, const double *speeds, double *c0, double *c1);

/* Continue from a saved history written into force, position, inputs, anchor (and the far field's values):
 * set the counters and recompute the stencils. */
void rg_stream_resume(rg_stream *s, int64_t head, int64_t interval);
/* rg_stream_resume of a stream whose history is another's (a quantity stream fed the same sources: its samples,
 * inputs and anchor copied from `history`, which has as many sources and lags; `history` may be s itself). */
void rg_stream_resume_as(rg_stream *s, const rg_stream *history, int64_t head, int64_t interval);

#endif
