/*
 * railgreen native runtime: streaming convolution (eq. 6) for N moving contacts and fixed observers.
 *
 * The C twin of core/streaming.py (RailStream), with the same time discretisation: samples every
 * kernel dt, forces and positions linear between communication points (the newest interval stays
 * live until the next step), trapezoidal weights with the static tail in the last lag.
 */
#ifndef RAIL_STREAM_H
#define RAIL_STREAM_H

#include "rail_kernel.h"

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
    double *scaled;        /* ring [n][4][M]: and force x weights, per weight contiguous in lag */
    int64_t head;          /* ring slot of lag 0 (the current time); lag l sits in slot head + l */
    int64_t interval;      /* samples since the last communication point */
    int64_t steps;         /* samples since start */
    double *inputs;        /* [2][n]: current (force, position) */
    double *anchor;        /* [2][n]: (force, position) at the last communication point */
} rg_stream;

/* Allocate a stream for n contacts and the observers (m); 0 on success. */
int rg_stream_init(rg_stream *s, const rg_kernel *kernel, int n, int n_obs, const double *observers,
                   int cross_coupling);
void rg_stream_free(rg_stream *s);

/* Reset the history: the forces (N) have acted for ever at the positions (m) (static) or never (rail at
 * rest); with speeds (m/s, may be NULL) they have moved at those speeds up to the positions. */
void rg_stream_start(rg_stream *s, const double *forces, const double *positions, int is_static, const double *speeds);
/* New inputs at the current time (they also shape the live samples of the last interval). */
void rg_stream_set_inputs(rg_stream *s, const double *forces, const double *positions);
/* Commit the live interval and move time on by n_samples >= 1 kernel steps. */
void rg_stream_advance(rg_stream *s, int64_t n_samples);

/* w (m) at the contacts' current positions, then at the observers: out[n + n_obs]. */
void rg_stream_displacements(rg_stream *s, double *out);
/* w one sample before now at the positions of then, without the current sample: out[n + n_obs]. */
void rg_stream_previous_displacements(rg_stream *s, double *out);
/* Displacement at the contacts one sample ahead from stream lags >= 1 (see streaming.py): out[n].
 * speeds (m/s) may be NULL (extrapolate from the last two known samples). */
void rg_stream_predicted(rg_stream *s, int64_t known_lag, const double *speeds, double *out);
/* Kernel weights (m/N) of each contact's own force at lags 0 and 1, one sample ahead. */
void rg_stream_compliances(rg_stream *s, int64_t known_lag, const double *speeds, double *c0, double *c1);

/* Continue from a saved history (arrays as in rg_stream; stencils are recomputed). */
void rg_stream_restore(rg_stream *s, const double *force, const double *position, const double *inputs,
                       const double *anchor, int64_t head, int64_t interval, int64_t steps);

#endif
