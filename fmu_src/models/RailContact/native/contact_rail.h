/*
 * railgreen native runtime: the rail carrying the wheel contacts, the C twin of core/contact.py (ContactRail)
 * with the same arithmetic: per contact the Hertz spring and, by contract, the unsprung mass and the primary
 * suspension, solved implicitly with the rail (rail_stream.h) at every kernel sample.
 */
#ifndef CONTACT_RAIL_H
#define CONTACT_RAIL_H

#include <stddef.h>

#include "rail_stream.h"

typedef enum { RG_SUSPENSION = 0, RG_WHEEL = 1, RG_HERTZ = 2 } rg_contract; /* railgreen.contact.CONTRACTS */

/* Shared by all contacts (railgreen.contact.ContactParameters): kg, N, N/m^1.5, N/m, N s/m, m/s^2. */
typedef struct {
    double mass, static_load, hertz_constant, suspension_stiffness, suspension_damping, gravity;
} rg_contact_parameters;

/* A roughness table (railgreen.contact.table_value), m: linear between its points, zero outside. */
typedef struct {
    const double *x, *r; /* [points] (points 0: no table) */
    size_t points;
} rg_table;

/* Rail-fixed roughness (railgreen.contact.Roughness), m: a table plus a sine. */
typedef struct {
    rg_table table;
    double amplitude, wavelength;
} rg_roughness;

/* Wheel-fixed roughness (railgreen.contact.WheelProfile), m: one table over the rolled distance s from 0 to the
 * circumference C (its last x), periodic; per contact whether its wheel carries it and its phase (m). */
typedef struct {
    rg_table table;     /* points 0: no profile */
    const int *carried; /* [n] */
    const double *phase; /* [n] */
} rg_wheel_profile;

/* The inputs of a communication point, per contact (those the contract does not have stay 0). */
typedef struct {
    const double *za, *vza, *S, *z, *vz, *x, *v, *r_wheel;
} rg_contact_inputs;

/* One sleeper's vertical pad - sleeper - ballast chain (railgreen.defects.SupportParameters): N/m, N s/m, kg, N/m,
 * N s/m, and the gap under the sleeper, m (< 0: a linear ballast that also pulls). */
typedef struct {
    double k_pad, c_pad, mass, k_ballast, c_ballast, gap;
} rg_support;

/* A chain and its state (railgreen.defects.SupportChain): z, dz/dt, d2z/dt2 (m, m/s, m/s^2), the seat's last two
 * displacements (m), the ballast touching (1.0) or not (0.0). */
typedef struct {
    rg_support p;
    double state[6];
} rg_chain;

typedef struct {
    rg_contract contract;
    int n;
    int n_defects;           /* defective sleepers: the streams' sources after the n contacts */
    const double *defect_x;  /* [n_defects], m */
    rg_chain *intact, *defective; /* [n_defects] each */
    double *defect_force;    /* [n_defects]: R = Q_intact - Q_defective, N, down on the rail, at the last sample */
    double *defect_values;   /* [3][n_defects]: the defective sleepers' Q_pad, Q_ballast (N), z (m) */
    int max_switches;        /* ballast-state switches tried per sample (railgreen.defects.MAX_SWITCHES) */
    rg_contact_parameters p;
    rg_roughness roughness;
    rg_wheel_profile wheel;
    rg_stream *stream;       /* [n_streams]: the rail's (its displacements are solved with), then streams fed the
                              * same sources (the sleeper quantities'; ContactRail.streams) */
    int n_streams;
    int trapezoidal_vehicle;                    /* the vehicle integrates the held force by the trapezoidal rule */
    double *z, *vz, *az, *force, *suspension;   /* the state at the last sample (railgreen.contact.Unsprung) */
    double *mean, *previous_mean, *applied, *given, *debt, *proxy_load, *before, *effective; /* contact.Exchange */
    double *offset, *w, *origin;                /* origin: x_start, m (a wheel's rolled distance is x - x_start) */
    double span, time;                          /* s: the last communication step, since the start */
    double *work;                               /* scratch: 2 s^2 + 8 s + 3 d s, s = n + d sources */
} rg_contact_rail;

/* n contacts of a contract on n_streams streams of n + n_defects sources each (owned by the caller; the first the
 * rail's, the others fed the same), the defective sleepers at defect_x (m; kept) with their supports after the
 * intact one (n_defects + 1 of them); 0 on success. */
int rg_contact_init(rg_contact_rail *rail, rg_contract contract, int n, rg_stream *streams, int n_streams,
                    int n_defects, const double *defect_x, const rg_support *supports);
void rg_contact_free(rg_contact_rail *rail);
/* Static equilibrium at the inputs' positions, the loads having moved at their speeds for ever. */
void rg_contact_start(rg_contact_rail *rail, const rg_contact_inputs *in);
/* Advance `samples` kernel samples from the current communication point, whose inputs these are. */
void rg_contact_step(rg_contact_rail *rail, const rg_contact_inputs *in, int64_t samples);
/* The force (N) defect j's support lacks at the start: intact minus defective pad force at rest under the start's
 * rail (railgreen.defects.Defects.start_mismatch; the streams start without the defects' forces). */
double rg_defect_start_mismatch(const rg_contact_rail *rail, int j);
/* F (N) with F_i = C_H max(base_i - sum_j slopes_ij F_j, 0)^1.5 from guess (Gauss-Seidel); 0, or -1 if it
 * does not converge. */
int rg_contact_forces(int n, const double *base, const double *slopes, double hertz_constant, double *force);
/* F >= 0 with F = C_H max(base - slope F, 0)^1.5 (railgreen.wheel.hertz_root). */
double rg_hertz_root(double base, double slope, double hertz_constant);
/* r(x) and dr/dx, m and m/m. */
double rg_roughness_value(const rg_roughness *r, double x);
double rg_roughness_slope(const rg_roughness *r, double x);
/* Contact i's wheel roughness r_w and dr_w/ds (m, m/m) after it has moved distance m from its start; 0 if its
 * wheel carries no profile. */
double rg_wheel_value(const rg_wheel_profile *w, int i, double distance);
double rg_wheel_slope(const rg_wheel_profile *w, int i, double distance);

#endif
