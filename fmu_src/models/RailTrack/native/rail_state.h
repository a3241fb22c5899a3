/*
 * railgreen native runtime: the RailTrack FMU state bytes, one layout for both runtimes (the Python one
 * writes it in railtrack.py, RailTrackModel.to_bytes): a little-endian header, then float64 values:
 * force ring [n][M], position ring [n][M], inputs [2][n], anchor [2][n], F [n], x [n], v [n], x_obs [k],
 * the (F, x, v) the stream started from [3n], x at the last communication point [n] and the step from it
 * [1] (s, 0 before the first step), the input derivatives given for the coming step (dF/dt, dx/dt,
 * dv/dt) [3][n] and whether each was given [3][n] (1.0 or 0.0), and with the fast method the far field's
 * values (rail_far.h): the rail's, then those of each sleeper quantity's stream (Q_pad, Q_ballast, z_sleeper), then
 * each observer quantity's (of v, a, M; their rings and inputs are the rail's, not stored again). The header's
 * `sleepers` is the number of sleepers; the observer quantities show in the far fields' size only (with the exact
 * method a state carries none of them: it restores in the same FMU built with other observer quantities).
 * Slot s of a ring holds lag s - head (mod M).
 */
#ifndef RAIL_STATE_H
#define RAIL_STATE_H

#include <stddef.h>
#include <stdint.h>

#define RG_STATE_MAGIC "RGSTATE"  /* and a NUL: 8 bytes */
#define RG_STATE_VERSION 7u /* 7: the sleepers' far fields (railgreen.railtrack.STATE_VERSION) */
#define RG_STATE_HASH_LENGTH 64

typedef struct {
    char magic[8];
    uint32_t version, contacts, observers, fast;
    int64_t n_lags, head, interval, steps_done;
    int32_t start_static, cross_coupling, delayed_inputs, sleepers;
    char kernel[RG_STATE_HASH_LENGTH];
} rg_state_header;

/* Bytes of a state of n contacts, k observers, M lags and far_values far-field values (all streams'; 0: exact method). */
size_t rg_state_size(int n, int k, int64_t n_lags, size_t far_values);

/* 0 if bytes are a state of this configuration, else -1 with the reason in why[why_size] (the text of
 * railgreen.railtrack.RailTrackModel.restore). */
int rg_state_check(const unsigned char *bytes, size_t size, int n, int k, int sleepers, int64_t n_lags,
                   size_t far_values, const char *kernel_hash, char *why, size_t why_size);

#endif
