/*
 * railgreen native runtime: the RailContact FMU state bytes, one layout for both runtimes (the Python one writes
 * it in contact_model.py, ContactRailModel.to_bytes): a little-endian header "<8s4I3qi64s" (magic, version,
 * contract, contacts, n_lags, head, interval, steps_done, flags (1: cross_coupling, 2: trapezoidal_vehicle), kernel
 * hash), then float64 values:
 * parameters, the contacts' wheel_phase and wheel_profile (0 or 1), inputs, the inputs the model started from, x at the last communication point, the rail's per-contact
 * arrays (RG_CONTACT_RAIL_ARRAYS of them), its last step and time, the defects' forces (D), the defective sleepers'
 * Q_pad, Q_ballast, z (3 D) and both chains' states (12 D), the rail stream's rings (contacts then defects), inputs
 * and anchor (the sleeper streams' are the same), then every stream's far field (the rail's, then each sleeper
 * quantity's).
 * Checked here without a model, so the Python runtime's shim refuses damaged bytes as the native runtime does.
 */
#ifndef CONTACT_STATE_H
#define CONTACT_STATE_H

#include <stddef.h>
#include <stdint.h>

#define RG_CONTACT_STATE_MAGIC "RGCONTC" /* and a NUL: 8 bytes */
#define RG_CONTACT_STATE_VERSION 5u      /* railgreen.contact_model.STATE_VERSION */
#define RG_CONTACT_STATE_HEADER 116      /* bytes of "<8s4I3qi64s" (railgreen.contact_model.STATE_HEADER) */
#define RG_CONTACT_RAIL_ARRAYS 16        /* z, vz, az, force, suspension, the Exchange but its span, offset, w, origin */
#define RG_CONTACT_WHEEL_ARRAYS 2        /* wheel_phase, wheel_profile */
#define RG_CONTACT_HASH_LENGTH 64

/* Bytes of a state of n contacts with `inputs` inputs each, `parameters` parameters, M lags, far_values far-field
 * values (all streams'; 0: exact method), `defects` defective sleepers (their force, values and two chains, and their
 * samples in the rings). */
size_t rg_contact_state_size(int n, int inputs, int parameters, int64_t n_lags, size_t far_values, int defects);

/* 0 if bytes are a state of this configuration (contract: its index in railgreen.contact.CONTRACTS), else -1 with
 * the reason in why[why_size] (the texts of railgreen.contact_model.ContactRailModel.restore). */
int rg_contact_state_check(const unsigned char *bytes, size_t size, int contract, int n, int inputs, int parameters,
                           int64_t n_lags, size_t far_values, int defects, const char *kernel_hash, char *why,
                           size_t why_size);

#endif
