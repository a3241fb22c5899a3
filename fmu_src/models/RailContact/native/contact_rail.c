/* railgreen native runtime: the rail carrying the wheel contacts (see contact_rail.h and core/contact.py). */
#include "contact_rail.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

int rg_contact_init(rg_contact_rail *rail, rg_contract contract, int n, rg_stream *streams, int n_streams,
                    int n_defects, const double *defect_x, const rg_support *supports)
{
    memset(rail, 0, sizeof *rail);
    rail->contract = contract;
    rail->n = n;
    rail->stream = streams;
    rail->n_streams = n_streams;
    rail->n_defects = n_defects;
    rail->defect_x = defect_x;
    double **fields[] = {&rail->z,    &rail->vz,    &rail->az,     &rail->force,      &rail->suspension,
                         &rail->mean, &rail->previous_mean, &rail->applied, &rail->given, &rail->debt,
                         &rail->proxy_load, &rail->before, &rail->effective, &rail->offset, &rail->w, &rail->origin};
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; f++) {
        if ((*fields[f] = calloc((size_t)n, sizeof(double))) == NULL) {
            return -1;
        }
    }
    size_t sources = (size_t)(n + n_defects), d = (size_t)n_defects + 1; /* (+1: no zero-size allocations) */
    rail->work = calloc(3 * sources * sources + 10 * sources, sizeof(double));
    rail->intact = calloc(d, sizeof(rg_chain));
    rail->defective = calloc(d, sizeof(rg_chain));
    rail->defect_force = calloc(d, sizeof(double));
    rail->defect_values = calloc(3 * d, sizeof(double));
    if (rail->work == NULL || rail->intact == NULL || rail->defective == NULL || rail->defect_force == NULL ||
        rail->defect_values == NULL) {
        return -1;
    }
    for (int j = 0; j < n_defects; j++) {
        rail->intact[j].p = supports[0];
        rail->defective[j].p = supports[j + 1];
    }
    for (int k = 0; k < n_streams; k++) { /* the defects' sources stand still at their sleepers */
        if (rg_stream_stand_still(&streams[k], n_defects, defect_x) != 0) {
            return -1;
        }
    }
    return 0;
}

void rg_contact_free(rg_contact_rail *rail)
{
    double *fields[] = {rail->z,    rail->vz,   rail->az,         rail->force,  rail->suspension,
                        rail->mean, rail->previous_mean, rail->applied, rail->given, rail->debt,
                        rail->proxy_load, rail->before, rail->effective, rail->offset, rail->w, rail->origin,
                        rail->work, rail->defect_force, rail->defect_values};
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; f++) {
        free(fields[f]);
    }
    free(rail->intact);
    free(rail->defective);
    memset(rail, 0, sizeof *rail);
}

/* ---- the defective sleepers' chains (railgreen.defects) ------------------------------------------- */
static int chain_touching(const rg_chain *c)
{
    return c->p.gap < 0 || c->state[5] == 1.0;
}

/* The pad force at the new sample is alpha + beta w, the sleeper's z and dz/dt z[0] + z[1] w, v[0] + v[1] w
 * (SupportChain.affine). */
static void chain_affine(const rg_chain *c, double dt, int touching, double *alpha, double *beta, double z_new[2],
                         double v_new[2])
{
    const rg_support *p = &c->p;
    double z = c->state[0], vz = c->state[1], az = c->state[2], w1 = c->state[3], w2 = c->state[4];
    double k_b = touching ? p->k_ballast : 0.0, c_b = touching ? p->c_ballast : 0.0;
    double lift = k_b * (p->gap < 0 ? 0.0 : p->gap);
    double rate = 1.5 / dt, rate_known = (-2.0 * w1 + 0.5 * w2) / dt;
    double z_free = z + dt * vz + dt * dt / 4 * az, v_free = vz + dt / 2 * az;
    double effective = p->mass + (p->k_pad + k_b) * dt * dt / 4 + (p->c_pad + c_b) * dt / 2;
    double a[2] = {(p->c_pad * rate_known - (p->k_pad + k_b) * z_free - (p->c_pad + c_b) * v_free + lift) / effective,
                   (p->k_pad + p->c_pad * rate) / effective};
    z_new[0] = z_free + dt * dt / 4 * a[0];
    z_new[1] = 0.0 + dt * dt / 4 * a[1];
    v_new[0] = v_free + dt / 2 * a[0];
    v_new[1] = 0.0 + dt / 2 * a[1];
    *alpha = p->c_pad * rate_known - p->k_pad * z_new[0] - p->c_pad * v_new[0];
    *beta = (p->k_pad + p->c_pad * rate) - p->k_pad * z_new[1] - p->c_pad * v_new[1];
}

static double chain_ballast(const rg_chain *c, double z, double vz, int touching)
{
    const rg_support *p = &c->p;
    if (p->gap < 0) {
        return p->k_ballast * z + p->c_ballast * vz;
    }
    return touching ? fmax(0.0, p->k_ballast * (z - p->gap) + p->c_ballast * vz) : 0.0;
}

/* Whether an assumed ballast state holds at the new sample with seat displacement w (SupportChain.consistent). */
static int chain_consistent(const rg_chain *c, double dt, double w, int touching)
{
    if (c->p.gap < 0) {
        return 1;
    }
    double alpha, beta, z[2], v[2];
    chain_affine(c, dt, touching, &alpha, &beta, z, v);
    double zn = z[0] + z[1] * w, vn = v[0] + v[1] * w;
    int carried = zn > c->p.gap && c->p.k_ballast * (zn - c->p.gap) + c->p.c_ballast * vn > 0.0;
    return carried == touching;
}

/* Move on with seat displacement w; out: pad force, ballast force, z (SupportChain.commit). */
static void chain_commit(rg_chain *c, double dt, double w, int touching, double out[3])
{
    double alpha, beta, z[2], v[2];
    chain_affine(c, dt, touching, &alpha, &beta, z, v);
    double zn = z[0] + z[1] * w, vn = v[0] + v[1] * w, pad = alpha + beta * w;
    double ballast = chain_ballast(c, zn, vn, touching);
    double an = (pad - ballast) / c->p.mass;
    double state[6] = {zn, vn, an, w, c->state[3], touching ? 1.0 : 0.0};
    memcpy(c->state, state, sizeof state);
    out[0] = pad;
    out[1] = chain_ballast(c, zn, vn, touching);
    out[2] = zn;
}

/* Static equilibrium under seat displacement w (SupportChain.rest). */
static void chain_rest(rg_chain *c, double w)
{
    const rg_support *p = &c->p;
    int touching = p->gap < 0 || w > p->gap;
    double k_b = touching ? p->k_ballast : 0.0;
    double z = (p->k_pad * w + k_b * (p->gap < 0 ? 0.0 : p->gap)) / (p->k_pad + k_b);
    double state[6] = {z, 0.0, 0.0, w, w, touching ? 1.0 : 0.0};
    memcpy(c->state, state, sizeof state);
}

double rg_defect_start_mismatch(const rg_contact_rail *rail, int j)
{
    const rg_chain *intact = &rail->intact[j], *defective = &rail->defective[j];
    return intact->p.k_pad * (intact->state[3] - intact->state[0]) -
           defective->p.k_pad * (defective->state[3] - defective->state[0]);
}

/* Solve the d x d system a x = b for `columns` right-hand sides (row-major b [d][columns], overwritten by x):
 * Gaussian elimination with partial pivoting (a is overwritten). */
static void solve_small(int d, double *a, int columns, double *b)
{
    for (int k = 0; k < d; k++) {
        int pivot = k;
        for (int i = k + 1; i < d; i++) {
            if (fabs(a[i * d + k]) > fabs(a[pivot * d + k])) {
                pivot = i;
            }
        }
        for (int j = 0; j < d && pivot != k; j++) {
            double t = a[k * d + j]; a[k * d + j] = a[pivot * d + j]; a[pivot * d + j] = t;
        }
        for (int j = 0; j < columns && pivot != k; j++) {
            double t = b[k * columns + j]; b[k * columns + j] = b[pivot * columns + j]; b[pivot * columns + j] = t;
        }
        for (int i = k + 1; i < d; i++) {
            double factor = a[i * d + k] / a[k * d + k];
            for (int j = k; j < d; j++) {
                a[i * d + j] -= factor * a[k * d + j];
            }
            for (int j = 0; j < columns; j++) {
                b[i * columns + j] -= factor * b[k * columns + j];
            }
        }
    }
    for (int k = d - 1; k >= 0; k--) {
        for (int j = 0; j < columns; j++) {
            double sum = b[k * columns + j];
            for (int i = k + 1; i < d; i++) {
                sum -= a[k * d + i] * b[i * columns + j];
            }
            b[k * columns + j] = sum / a[k * d + k];
        }
    }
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

/* The streams' sources: the contacts' force (N), position (m), speed (m/s), then the defects' (standing). */
static void sources_of(const rg_contact_rail *rail, const double *force, const double *x, const double *v,
                       double *out_force, double *out_x, double *out_v)
{
    int n = rail->n;
    for (int i = n - 1; i >= 0; i--) { /* (out_force may be force) */
        out_force[i] = force[i];
        out_x[i] = x[i];
        out_v[i] = v[i];
    }
    for (int j = 0; j < rail->n_defects; j++) {
        out_force[n + j] = rail->defect_force[j];
        out_x[n + j] = rail->defect_x[j];
        out_v[n + j] = 0.0;
    }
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
    int n = rail->n, sources = n + rail->n_defects;
    double load[sources], x[sources], v[sources], w0[sources + rail->stream->n_obs];
    memset(load, 0, sizeof load); /* (filled below: for the compiler, which cannot tell n > 0) */
    for (int i = 0; i < n; i++) {
        load[i] = rail->contract == RG_WHEEL ? in->S[i] + p->mass * p->gravity : static_force(p);
    }
    sources_of(rail, load, in->x, in->v, load, x, v);
    for (int k = 0; k < rail->n_streams; k++) {
        rg_stream_start(&rail->stream[k], load, x, 1, v);
    }
    rg_stream_displacements(rail->stream, w0);
    for (int j = 0; j < rail->n_defects; j++) { /* the streams start without the defects' forces */
        chain_rest(&rail->intact[j], w0[n + j]);
        chain_rest(&rail->defective[j], w0[n + j]);
        rail->defect_force[j] = 0.0;
        rail->defect_values[j] = rail->defect_values[rail->n_defects + j] = rail->defect_values[2 * rail->n_defects + j] = 0.0;
    }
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
    memset(base, 0, sizeof base); /* (filled below: for the compiler, which cannot tell n > 0) */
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

/* The contact forces of one sample with the rail's w = w_known + c0 F at the contacts (c0 n x n); force: in the
 * guess, out the forces; the wheels' state moves on (ContactRail._contact_solve). */
static void contact_solve(rg_contact_rail *rail, const rg_contact_inputs *in, const double *s_slope, double tau,
                          const double *w_known, const double *c0, const double *roughness, double *force,
                          double *slopes)
{
    int n = rail->n;
    if (rail->contract == RG_HERTZ && rail->p.mass == 0) {
        double base[n];
        memset(base, 0, sizeof base);
        for (int i = 0; i < n; i++) {
            rail->z[i] = in->z[i] + in->vz[i] * tau;
            rail->vz[i] = in->vz[i];
            base[i] = rail->z[i] + rail->offset[i] - w_known[i] + roughness[i];
        }
        rg_contact_forces(n, base, c0, rail->p.hertz_constant, force);
    } else {
        implicit_wheels(rail, in, s_slope, tau, w_known, c0, roughness, force, slopes);
    }
}

/* R = A + B F per defect for the ballast states `touching` (railgreen.defects: Defects.affine, eliminate), with
 * w_known and c0 over all s sources: shift[d], gain[d][n]. */
static void defect_affine(const rg_contact_rail *rail, const int *touching, const double *w_known, const double *c0,
                          double *shift, double *gain)
{
    int n = rail->n, d = rail->n_defects, s = n + d;
    double dt = rail->stream->kernel->dt, a[d], b[d], system[d * d], rhs[d * (n + 1)];
    for (int j = 0; j < d; j++) {
        double alpha_i, beta_i, alpha_d, beta_d, z[2], v[2];
        chain_affine(&rail->intact[j], dt, 1, &alpha_i, &beta_i, z, v);
        chain_affine(&rail->defective[j], dt, touching[j], &alpha_d, &beta_d, z, v);
        a[j] = alpha_i - alpha_d;
        b[j] = beta_i - beta_d;
    }
    for (int j = 0; j < d; j++) {
        for (int k = 0; k < d; k++) {
            system[j * d + k] = (j == k ? 1.0 : 0.0) - b[j] * c0[(n + j) * s + n + k];
        }
        rhs[j * (n + 1)] = a[j] + b[j] * w_known[n + j];
        for (int i = 0; i < n; i++) {
            rhs[j * (n + 1) + 1 + i] = b[j] * c0[(n + j) * s + i];
        }
    }
    solve_small(d, system, n + 1, rhs);
    for (int j = 0; j < d; j++) {
        shift[j] = rhs[j * (n + 1)];
        for (int i = 0; i < n; i++) {
            gain[j * n + i] = rhs[j * (n + 1) + 1 + i];
        }
    }
}

/* One sample's contact forces with the defects' (ContactRail._solve_with_defects): the ballast states tried from the
 * last ones, switched where the result contradicts them; w at the contacts into rail->w. */
static void solve_with_defects(rg_contact_rail *rail, const rg_contact_inputs *in, const double *s_slope, double tau,
                               const double *w_known, const double *c0, const double *roughness, double *force,
                               double *slopes)
{
    int n = rail->n, d = rail->n_defects, s = n + d;
    double dt = rail->stream->kernel->dt;
    double saved[5][n], *wheels[5] = {rail->z, rail->vz, rail->az, rail->force, rail->suspension};
    double shift[d], gain[d * n], known[n], compliance[n * n], reaction[d], seat[d], all[s];
    int touching[d];
    for (int k = 0; k < 5; k++) {
        memcpy(saved[k], wheels[k], sizeof saved[k]);
    }
    for (int j = 0; j < d; j++) {
        touching[j] = chain_touching(&rail->defective[j]);
    }
    for (int attempt = 0; attempt < rail->max_switches; attempt++) {
        for (int k = 0; k < 5; k++) {
            memcpy(wheels[k], saved[k], sizeof saved[k]);
        }
        memcpy(force, rail->force, (size_t)n * sizeof(double));
        defect_affine(rail, touching, w_known, c0, shift, gain);
        for (int i = 0; i < n; i++) {
            double sum = 0.0;
            for (int j = 0; j < d; j++) {
                sum += c0[i * s + n + j] * shift[j];
            }
            known[i] = w_known[i] + sum;
            for (int k = 0; k < n; k++) {
                double coupled = 0.0;
                for (int j = 0; j < d; j++) {
                    coupled += c0[i * s + n + j] * gain[j * n + k];
                }
                compliance[i * n + k] = c0[i * s + k] + coupled;
            }
        }
        contact_solve(rail, in, s_slope, tau, known, compliance, roughness, force, slopes);
        for (int j = 0; j < d; j++) {
            reaction[j] = shift[j] + row_dot(n, gain, j, force);
        }
        memcpy(all, force, (size_t)n * sizeof(double));
        memcpy(all + n, reaction, (size_t)d * sizeof(double));
        int wrong = 0;
        for (int j = 0; j < d; j++) {
            seat[j] = w_known[n + j] + row_dot(s, c0, n + j, all);
            if (!chain_consistent(&rail->defective[j], dt, seat[j], touching[j])) {
                touching[j] = !touching[j];
                wrong = 1;
            }
        }
        if (!wrong) {
            break;
        }
    }
    for (int i = 0; i < n; i++) {
        rail->w[i] = known[i] + row_dot(n, compliance, i, force);
    }
    for (int j = 0; j < d; j++) {
        double out[3];
        rail->defect_force[j] = reaction[j];
        chain_commit(&rail->intact[j], dt, seat[j], 1, out);
        chain_commit(&rail->defective[j], dt, seat[j], touching[j], out);
        for (int q = 0; q < 3; q++) {
            rail->defect_values[q * d + j] = out[q];
        }
    }
}

/* One kernel sample, tau s after the communication point: solve each contact with the rail, then commit. */
static void advance_sample(rg_contact_rail *rail, const rg_contact_inputs *in, const double *s_slope, double tau)
{
    int n = rail->n, s = n + rail->n_defects;
    double *c0 = rail->work, *c1 = c0 + s * s, *slopes = c1 + s * s, *x = slopes + s * s, *w_known = x + s;
    double *roughness = w_known + s, *force = roughness + s, *forces = force + s, *speeds = forces + s;
    double *positions = speeds + s;
    for (int i = 0; i < n; i++) {
        x[i] = in->x[i] + in->v[i] * tau;
    }
    sources_of(rail, rail->force, x, in->v, forces, positions, speeds);
    rg_stream_compliance_matrices(rail->stream, speeds, c0, c1);
    rg_stream_predicted(rail->stream, 0, speeds, w_known);
    for (int i = 0; i < s; i++) {
        w_known[i] = w_known[i] + row_dot(s, c1, i, forces);
    }
    for (int i = 0; i < n; i++) {
        roughness[i] = rg_roughness_value(&rail->roughness, x[i]) + in->r_wheel[i] +
                       rg_wheel_value(&rail->wheel, i, x[i] - rail->origin[i]);
        force[i] = rail->force[i];
    }
    if (rail->n_defects == 0) {
        contact_solve(rail, in, s_slope, tau, w_known, c0, roughness, force, slopes);
        for (int i = 0; i < n; i++) {
            rail->w[i] = w_known[i] + row_dot(n, c0, i, force);
        }
    } else {
        solve_with_defects(rail, in, s_slope, tau, w_known, c0, roughness, force, slopes);
    }
    memcpy(rail->force, force, (size_t)n * sizeof(double));
    sources_of(rail, force, x, in->v, forces, positions, speeds);
    for (int k = 0; k < rail->n_streams; k++) {
        rg_stream_advance(&rail->stream[k], 1.0);
        rg_stream_set_inputs(&rail->stream[k], forces, positions);
    }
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
