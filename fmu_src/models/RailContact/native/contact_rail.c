/* railgreen native runtime: the rail carrying the wheel contacts (see contact_rail.h and core/contact.py). */
#include "contact_rail.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

int rg_contact_init(rg_contact_rail *rail, rg_contract contract, int n, rg_stream *stream)
{
    memset(rail, 0, sizeof *rail);
    rail->contract = contract;
    rail->n = n;
    rail->stream = stream;
    double **fields[] = {&rail->z,    &rail->vz,    &rail->az,     &rail->force,      &rail->suspension,
                         &rail->mean, &rail->previous_mean, &rail->applied, &rail->given, &rail->debt,
                         &rail->proxy_load, &rail->before, &rail->effective, &rail->offset, &rail->w, &rail->origin};
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; f++) {
        if ((*fields[f] = calloc((size_t)n, sizeof(double))) == NULL) {
            return -1;
        }
    }
    rail->work = calloc((size_t)(2 * n * n + 8 * n), sizeof(double));
    return rail->work == NULL ? -1 : 0;
}

void rg_contact_free(rg_contact_rail *rail)
{
    double *fields[] = {rail->z,    rail->vz,   rail->az,         rail->force,  rail->suspension,
                        rail->mean, rail->previous_mean, rail->applied, rail->given, rail->debt,
                        rail->proxy_load, rail->before, rail->effective, rail->offset, rail->w, rail->origin,
                        rail->work};
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; f++) {
        free(fields[f]);
    }
    memset(rail, 0, sizeof *rail);
}

/* ---- roughness, the Hertz root, the contact forces ---------------------------------------------- */
/* Segment of x in the table (as numpy's interp / searchsorted), x inside [x_0, x_last]. */
static size_t segment_of(const rg_table *r, double x)
{
    size_t lo = 0, hi = r->points - 1; /* x_lo <= x, x_hi > x unless x is the last point */
    while (hi - lo > 1) {
        size_t mid = (lo + hi) / 2;
        if (r->x[mid] <= x) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

/* A table's r at x (railgreen.contact.table_value, numpy's interp), points > 0. */
static double table_value(const rg_table *r, double x)
{
    if (x == r->x[r->points - 1]) {
        return r->r[r->points - 1];
    }
    if (x >= r->x[0] && x < r->x[r->points - 1]) {
        size_t j = segment_of(r, x);
        double slope = (r->r[j + 1] - r->r[j]) / (r->x[j + 1] - r->x[j]);
        return slope * (x - r->x[j]) + r->r[j];
    }
    return 0.0;
}

/* A table's dr/dx at x (railgreen.contact.table_slope), points > 0. */
static double table_slope(const rg_table *r, double x)
{
    if (x >= r->x[0] && x < r->x[r->points - 1]) {
        size_t j = segment_of(r, x);
        return (r->r[j + 1] - r->r[j]) / (r->x[j + 1] - r->x[j]);
    }
    return 0.0;
}

double rg_roughness_value(const rg_roughness *r, double x)
{
    double value = r->amplitude * sin(2 * M_PI * x / r->wavelength);
    return r->table.points > 0 ? value + table_value(&r->table, x) : value;
}

double rg_roughness_slope(const rg_roughness *r, double x)
{
    double k = 2 * M_PI / r->wavelength;
    double value = r->amplitude * k * cos(k * x);
    return r->table.points > 0 ? value + table_slope(&r->table, x) : value;
}

/* s = (phase + distance) mod C in [0, C) (railgreen.contact.WheelProfile.rolled). */
static double rolled(const rg_wheel_profile *w, int i, double distance)
{
    double circumference = w->table.x[w->table.points - 1];
    double s = fmod(w->phase[i] + distance, circumference);
    if (s < 0) {
        s += circumference;
    }
    return s >= circumference ? s - circumference : s;
}

double rg_wheel_value(const rg_wheel_profile *w, int i, double distance)
{
    return w->table.points > 0 && w->carried[i] ? table_value(&w->table, rolled(w, i, distance)) : 0.0;
}

double rg_wheel_slope(const rg_wheel_profile *w, int i, double distance)
{
    return w->table.points > 0 && w->carried[i] ? table_slope(&w->table, rolled(w, i, distance)) : 0.0;
}

double rg_hertz_root(double base, double slope, double ch)
{
    if (base <= 0) {
        return 0.0; /* loss of contact */
    }
    double lo = 0.0, hi = base / slope; /* at hi the compression is zero */
    double force = fmin(ch * pow(base, 1.5), 0.5 * (lo + hi));
    for (int i = 0; i < 200; i++) {
        double compression = fmax(base - slope * force, 0.0);
        double residual = force - ch * pow(compression, 1.5);
        if (fabs(residual) <= 1e-12 * fmax(force, 1.0)) {
            break; /* converged: return the force whose residual was checked */
        }
        if (residual > 0) {
            hi = force;
        } else {
            lo = force;
        }
        double step = force - residual / (1 + 1.5 * ch * slope * sqrt(compression));
        force = (lo < step && step < hi) ? step : 0.5 * (lo + hi);
        if (hi - lo <= 1e-15 * fmax(hi, 1.0)) {
            break;
        }
    }
    return force;
}

/* sum_j a[i][j] b[j] */
static double row_dot(int n, const double *a, int i, const double *b)
{
    double sum = 0.0;
    for (int j = 0; j < n; j++) {
        sum += a[i * n + j] * b[j];
    }
    return sum;
}

int rg_contact_forces(int n, const double *base, const double *slopes, double ch, double *force)
{
    double previous[n];
    for (int iteration = 0; iteration < 100; iteration++) {
        memcpy(previous, force, sizeof previous);
        for (int i = 0; i < n; i++) {
            double others = row_dot(n, slopes, i, force) - slopes[i * n + i] * force[i];
            force[i] = rg_hertz_root(base[i] - others, slopes[i * n + i], ch);
        }
        double change = 0.0, size = 1.0;
        for (int i = 0; i < n; i++) {
            change = fmax(change, fabs(force[i] - previous[i]));
            size = fmax(size, fabs(force[i]));
        }
        if (change <= 1e-13 * size) {
            return 0;
        }
    }
    return -1;
}

/* ---- start -------------------------------------------------------------------------------------- */
static double static_force(const rg_contact_parameters *p)
{
    return p->static_load + p->mass * p->gravity;
}

/* S = S0 + k (za - z) + c (vza - vz), the attachment extrapolated tau s past the communication point. */
static double suspension_force(const rg_contact_rail *rail, const rg_contact_inputs *in, int i, double tau,
                               double z, double vz)
{
    const rg_contact_parameters *p = &rail->p;
    double za = in->za[i] + in->vza[i] * tau;
    return p->static_load + p->suspension_stiffness * (za - z) + p->suspension_damping * (in->vza[i] - vz);
}

void rg_contact_start(rg_contact_rail *rail, const rg_contact_inputs *in)
{
    const rg_contact_parameters *p = &rail->p;
    int n = rail->n;
    double load[n], w0[n + rail->stream->n_obs];
    memset(load, 0, sizeof load); /* (filled below: for the compiler, which cannot tell n > 0) */
    for (int i = 0; i < n; i++) {
        load[i] = rail->contract == RG_WHEEL ? in->S[i] + p->mass * p->gravity : static_force(p);
    }
    rg_stream_start(rail->stream, load, in->x, 1, in->v);
    rg_stream_displacements(rail->stream, w0);
    for (int i = 0; i < n; i++) {
        rail->origin[i] = in->x[i];
        double r0 = rg_roughness_value(&rail->roughness, in->x[i]) + in->r_wheel[i] + rg_wheel_value(&rail->wheel, i, 0.0);
        double slope = rg_roughness_slope(&rail->roughness, in->x[i]) + rg_wheel_slope(&rail->wheel, i, 0.0);
        double vz0 = -in->v[i] * slope; /* the wheel already follows the rail's and its own roughness */
        double z0 = rail->contract == RG_SUSPENSION ? in->za[i] : rail->contract == RG_HERTZ ? in->z[i] : 0.0;
        rail->offset[i] = w0[i] + pow(load[i] / p->hertz_constant, 2.0 / 3.0) - r0 - z0;
        if (rail->contract == RG_HERTZ) {
            vz0 = in->vz[i];
        }
        double suspension = rail->contract == RG_SUSPENSION ? suspension_force(rail, in, i, 0.0, z0, vz0)
                                                            : load[i] - p->mass * p->gravity;
        rail->az[i] = p->mass > 0 ? (suspension + p->mass * p->gravity - load[i]) / p->mass : 0.0;
        rail->z[i] = z0;
        rail->vz[i] = vz0;
        rail->force[i] = load[i];
        rail->suspension[i] = suspension;
        double exchanged = rail->contract == RG_SUSPENSION ? suspension : load[i];
        rail->mean[i] = rail->previous_mean[i] = rail->applied[i] = rail->given[i] = rail->effective[i] = exchanged;
        rail->debt[i] = 0.0;
        rail->proxy_load[i] = load[i];
        rail->before[i] = rail->contract == RG_HERTZ ? vz0 : rail->contract == RG_WHEEL ? in->S[i] : load[i];
        rail->w[i] = w0[i];
    }
    rail->span = 0.0;
    rail->time = 0.0;
}

/* ---- stepping ----------------------------------------------------------------------------------- */
/* hertz: the interface model starts at the vehicle's z, vz, with the load Q its last step implies. */
static void start_proxy(rg_contact_rail *rail, const rg_contact_inputs *in)
{
    const rg_contact_parameters *p = &rail->p;
    for (int i = 0; i < rail->n; i++) {
        if (rail->span > 0) {
            rail->proxy_load[i] = rail->given[i] + p->mass * (in->vz[i] - rail->before[i]) / rail->span;
        }
        rail->z[i] = in->z[i];
        rail->vz[i] = in->vz[i];
        rail->az[i] = p->mass > 0 ? (rail->proxy_load[i] - rail->force[i]) / p->mass : 0.0;
    }
}

/* After a step: its mean force and the force a Jacobi master's vehicle applies over the next, in effect and held
 * (railgreen.contact: ContactRail._exchange, held_output). */
static void exchange(rg_contact_rail *rail, const rg_contact_inputs *in, const double *mean, double span)
{
    for (int i = 0; i < rail->n; i++) {
        rail->given[i] = rail->effective[i];
        rail->debt[i] = rail->debt[i] + span * (rail->given[i] - mean[i]);
        rail->previous_mean[i] = rail->mean[i];
        rail->mean[i] = mean[i];
        rail->effective[i] = 2 * mean[i] - rail->previous_mean[i] - rail->debt[i] / span;
        rail->applied[i] = rail->trapezoidal_vehicle ? 2 * rail->effective[i] - rail->applied[i] : rail->effective[i];
        if (rail->contract == RG_HERTZ) {
            rail->before[i] = in->vz[i];
        } else if (rail->contract == RG_WHEEL) {
            rail->before[i] = in->S[i];
        }
    }
    rail->span = span;
}

/* The unsprung masses over one sample (Newmark average acceleration) solved with the contacts; force: in the
 * last forces, out the new ones. */
static void implicit_wheels(rg_contact_rail *rail, const rg_contact_inputs *in, const double *s_slope, double tau,
                            const double *w_known, const double *c0, const double *roughness, double *force,
                            double *slopes)
{
    const rg_contact_parameters *p = &rail->p;
    int n = rail->n, suspended = rail->contract == RG_SUSPENSION;
    double dt = rail->stream->kernel->dt;
    double k = suspended ? p->suspension_stiffness : 0.0, c = suspended ? p->suspension_damping : 0.0;
    double z_free[n], v_free[n], load[n], base[n];
    double effective_mass = p->mass + k * dt * dt / 4 + c * dt / 2;
    double compliance = dt * dt / (4 * effective_mass);
    for (int i = 0; i < n; i++) {
        z_free[i] = rail->z[i] + dt * rail->vz[i] + dt * dt / 4 * rail->az[i];
        v_free[i] = rail->vz[i] + dt / 2 * rail->az[i];
        double applied = suspended ? suspension_force(rail, in, i, tau, z_free[i], v_free[i])
                         : rail->contract == RG_WHEEL ? in->S[i] + s_slope[i] * tau
                                                      : rail->proxy_load[i] - p->mass * p->gravity;
        load[i] = applied + p->mass * p->gravity;
        base[i] = z_free[i] + compliance * load[i] + rail->offset[i] - w_known[i] + roughness[i];
    }
    for (int e = 0; e < n * n; e++) {
        slopes[e] = c0[e] + (e % (n + 1) == 0 ? compliance : 0.0);
    }
    rg_contact_forces(n, base, slopes, p->hertz_constant, force);
    for (int i = 0; i < n; i++) {
        double az = (load[i] - force[i]) / effective_mass;
        rail->z[i] = z_free[i] + dt * dt / 4 * az;
        rail->vz[i] = v_free[i] + dt / 2 * az;
        rail->az[i] = az;
        if (suspended) {
            rail->suspension[i] = suspension_force(rail, in, i, tau, rail->z[i], rail->vz[i]);
        }
    }
}

/* One kernel sample, tau s after the communication point: solve each contact with the rail, then commit. */
static void advance_sample(rg_contact_rail *rail, const rg_contact_inputs *in, const double *s_slope, double tau)
{
    int n = rail->n;
    const rg_contact_parameters *p = &rail->p;
    double *c0 = rail->work, *c1 = c0 + n * n, *x = c1 + n * n, *w_known = x + n, *roughness = w_known + n;
    double *force = roughness + n, *slopes = c1; /* c1 is spent once w_known is known */
    for (int i = 0; i < n; i++) {
        x[i] = in->x[i] + in->v[i] * tau;
    }
    rg_stream_compliance_matrices(rail->stream, in->v, c0, c1);
    rg_stream_predicted(rail->stream, 0, in->v, w_known);
    for (int i = 0; i < n; i++) {
        w_known[i] = w_known[i] + row_dot(n, c1, i, rail->force);
        roughness[i] = rg_roughness_value(&rail->roughness, x[i]) + in->r_wheel[i] +
                       rg_wheel_value(&rail->wheel, i, x[i] - rail->origin[i]);
        force[i] = rail->force[i];
    }
    if (rail->contract == RG_HERTZ && p->mass == 0) {
        double base[n];
        memset(base, 0, sizeof base);
        for (int i = 0; i < n; i++) {
            rail->z[i] = in->z[i] + in->vz[i] * tau;
            rail->vz[i] = in->vz[i];
            base[i] = rail->z[i] + rail->offset[i] - w_known[i] + roughness[i];
        }
        rg_contact_forces(n, base, c0, p->hertz_constant, force);
    } else {
        implicit_wheels(rail, in, s_slope, tau, w_known, c0, roughness, force, slopes);
    }
    for (int i = 0; i < n; i++) {
        rail->force[i] = force[i];
        rail->w[i] = w_known[i] + row_dot(n, c0, i, force);
    }
    rg_stream_advance(rail->stream, 1.0);
    rg_stream_set_inputs(rail->stream, force, x);
}

void rg_contact_step(rg_contact_rail *rail, const rg_contact_inputs *in, int64_t samples)
{
    int n = rail->n, suspended = rail->contract == RG_SUSPENSION;
    double dt = rail->stream->kernel->dt, span = (double)samples * dt, impulse[n], mean[n], s_slope[n];
    if (rail->contract == RG_HERTZ) {
        start_proxy(rail, in);
    }
    for (int i = 0; i < n; i++) { /* wheel: S linear from the last two points (held at the first step) */
        s_slope[i] = rail->contract == RG_WHEEL && rail->span > 0 ? (in->S[i] - rail->before[i]) / rail->span : 0.0;
        impulse[i] = 0.0;
    }
    for (int64_t k = 1; k <= samples; k++) {
        double before[n];
        memcpy(before, suspended ? rail->suspension : rail->force, sizeof before);
        advance_sample(rail, in, s_slope, (double)k * dt);
        const double *after = suspended ? rail->suspension : rail->force;
        for (int i = 0; i < n; i++) {
            impulse[i] += 0.5 * (before[i] + after[i]);
        }
    }
    for (int i = 0; i < n; i++) {
        mean[i] = impulse[i] / (double)samples;
    }
    exchange(rail, in, mean, span);
    rail->time += span;
}
