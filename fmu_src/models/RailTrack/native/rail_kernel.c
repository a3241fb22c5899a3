/* railgreen native runtime: kernel file, expansion and evaluation (see rail_kernel.h). */
#include "rail_kernel.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define EXPAND_BLOCK 8 /* lags expanded together: one cache line of each lag-innermost row */

typedef struct {
    int64_t n_lags, rank, offsets, half, nodes, ref_rank, ref_nodes, poles, near_lags;
} file_shape;

static int fail(char *error, size_t size, const char *what, const char *path)
{
    snprintf(error, size, "kernel file %s: %s", path, what);
    return -1;
}

static int read_exact(FILE *file, void *data, size_t bytes)
{
    return fread(data, 1, bytes, file) == bytes ? 0 : -1;
}

/* Position-weighted sum of the 32-bit words after the header (mod 2^64): kernel.py writes the same. */
static uint64_t payload_checksum(const uint32_t *words, size_t count)
{
    uint64_t sum = 0;
    for (size_t i = 0; i < count; i++) {
        sum += (uint64_t)words[i] * (2u * (uint64_t)i + 1u);
    }
    return sum;
}

/* rows[l][c] = sum_r time[l][r] space[r][c] for lags l0 .. l0+count-1 (float32 inputs, double sums). */
static void expand_rows(const float *time, const float *space, int64_t rank, int64_t columns, int64_t l0,
                        int64_t count, double *rows)
{
    for (int64_t b = 0; b < count; b++) {
        double *row = rows + b * columns;
        memset(row, 0, (size_t)columns * sizeof(double));
        for (int64_t r = 0; r < rank; r++) {
            double t = (double)time[(l0 + b) * rank + r];
            const float *basis = space + r * columns;
            for (int64_t c = 0; c < columns; c++) {
                row[c] += t * (double)basis[c];
            }
        }
    }
}

/* The table of lambda_q^k, k = -1 .. RG_FAR_POWERS (1 / lambda, 1, lambda, ...), and its real parts (Re, -Im). */
static void fill_powers(rg_kernel *k)
{
    for (int64_t row = 0; row < RG_FAR_POWERS + 2; row++) {
        for (int64_t q = 0; q < k->n_poles; q++) {
            const double *pole = k->poles + 2 * q;
            double *power = k->powers + (row * k->n_poles + q) * 2, *parts = k->real_parts + (row * k->n_poles + q) * 2;
            if (row == 0) { /* 1 / lambda, as (1 + 0i) / lambda */
                double denominator = pole[0] * pole[0] + pole[1] * pole[1];
                power[0] = pole[0] / denominator;
                power[1] = -pole[1] / denominator;
            } else {
                rg_pole_power(pole, (double)(row - 1), power);
            }
            parts[0] = power[0];
            parts[1] = -power[1];
        }
    }
}

/* The pole table Re sum_q C_q(n, p, y) lambda_q^l, l = 0 .. span - L - 1 (kernel lags L .. span - 1 as the far field
 * has them), on the support table's layout, from the table of lambda^k. */
static void fill_pole_support(rg_kernel *k)
{
    int64_t lags = k->near_span - k->near_lags, nn = k->nodes, q2 = 2 * k->n_poles, offsets = 2 * k->bays + 1;
    const double *powers = k->powers + q2; /* lambda^0 onwards */
    for (int64_t n = 0; n < offsets; n++) {
        for (int64_t p = 0; p < nn; p++) {
            for (int64_t y = 0; y < nn; y++) {
                const double *residue = k->residues + ((n * nn + y) * nn + p) * q2;
                double *row = k->pole_support + ((n * nn + p) * nn + y) * lags;
                for (int64_t l = 0; l < lags; l++) {
                    double sum = 0.0;
                    for (int64_t q = 0; q < q2; q += 2) {
                        sum += residue[q] * powers[l * q2 + q] - residue[q + 1] * powers[l * q2 + q + 1];
                    }
                    row[l] = sum;
                }
            }
        }
    }
}

/* A table of `count` doubles and RG_TABLE_PADDING zeros after it (the hot loops read whole vectors past a row). */
static double *padded_table(size_t count)
{
    return calloc(count + RG_TABLE_PADDING, sizeof(double));
}

/* Support table of lags 0..m-1 (stride m): stored sources p_j, j < half, and their mirror
 * g(p, y, n) = g(d - p, d - y, -n). */
static void expand_support(double *table, int64_t m, const file_shape *s, const float *time, const float *space,
                           double *rows)
{
    int64_t nn = s->nodes, nb = s->offsets, half = s->half, columns = nb * half * nn;
    for (int64_t l0 = 0; l0 < m; l0 += EXPAND_BLOCK) {
        int64_t count = m - l0 < EXPAND_BLOCK ? m - l0 : EXPAND_BLOCK;
        expand_rows(time, space, s->rank, columns, l0, count, rows);
        for (int64_t n = 0; n < nb; n++) {
            for (int64_t j = 0; j < half; j++) {
                for (int64_t y = 0; y < nn; y++) {
                    int64_t c = (n * half + j) * nn + y;
                    double *direct = table + ((n * nn + j) * nn + y) * m + l0;
                    int64_t mirror_p = nn - 1 - j;
                    double *mirror = table + (((nb - 1 - n) * nn + mirror_p) * nn + (nn - 1 - y)) * m + l0;
                    for (int64_t b = 0; b < count; b++) {
                        direct[b] = rows[b * columns + c];
                        if (mirror_p >= half) {
                            mirror[b] = rows[b * columns + c];
                        }
                    }
                }
            }
        }
    }
}

static void expand_reference(double *table, int64_t m, const file_shape *s, const float *time, const float *space,
                             double *rows)
{
    int64_t columns = s->ref_nodes;
    for (int64_t l0 = 0; l0 < m; l0 += EXPAND_BLOCK) {
        int64_t count = m - l0 < EXPAND_BLOCK ? m - l0 : EXPAND_BLOCK;
        expand_rows(time, space, s->ref_rank, columns, l0, count, rows);
        for (int64_t c = 0; c < columns; c++) {
            for (int64_t b = 0; b < count; b++) {
                table[c * m + l0 + b] = rows[b * columns + c];
            }
        }
    }
}

static const char *header_errors[] = {"", "not a railgreen kernel (bad magic)",
                                      "kernel format version differs from this runtime's", "truncated header",
                                      "header values out of range"};

/* 0, or minus the index of the problem in header_errors. */
static int read_header(FILE *file, rg_kernel *k, file_shape *s, uint32_t *meta_bytes, uint64_t *checksum)
{
    char magic[8];
    uint32_t version_and_meta[2];
    double reals[5];
    if (read_exact(file, magic, 8) || memcmp(magic, RG_KERNEL_MAGIC, 8) != 0) {
        return -1;
    }
    if (read_exact(file, version_and_meta, sizeof version_and_meta) || version_and_meta[0] != RG_KERNEL_VERSION) {
        return -2;
    }
    *meta_bytes = version_and_meta[1];
    if (read_exact(file, s, sizeof *s) || read_exact(file, reals, sizeof reals) ||
        read_exact(file, k->hash, RG_HASH_LENGTH) || read_exact(file, checksum, sizeof *checksum)) {
        return -3;
    }
    k->hash[RG_HASH_LENGTH] = '\0';
    k->spacing = reals[0];
    k->dt = reals[1];
    k->reference_step = reals[2];
    k->influence_range = reals[3];
    k->taper = reals[4];
    k->n_poles = s->poles;
    k->near_lags = s->near_lags;
    k->n_lags = s->n_lags;
    k->bays = (s->offsets - 1) / 2;
    k->nodes = s->nodes;
    k->ref_nodes = s->ref_nodes;
    k->node_step = k->spacing / (double)(k->nodes - 1);
    int sane = s->n_lags >= 2 && s->rank >= 1 && s->offsets >= 1 && s->offsets % 2 == 1 && s->nodes >= 4 &&
               s->half >= 1 && s->half <= s->nodes && 2 * s->half >= s->nodes && s->ref_rank >= 1 &&
               s->ref_nodes >= 4 && k->spacing > 0 && k->dt > 0 && k->reference_step > 0 && k->influence_range > 0 &&
               k->taper > 0 && k->taper < k->influence_range && s->poles >= 1 && s->poles <= RG_MAX_POLES &&
               s->near_lags >= 1 && s->near_lags < s->n_lags &&
               s->n_lags < 100000000 && s->rank < 100000 && s->offsets < 100000 && s->nodes < 10000 &&
               s->ref_nodes < 10000000 && s->ref_rank < 100000 && *meta_bytes % 4 == 0 && *meta_bytes < (1u << 24);
    if (!sane) {
        return -4;
    }
    k->near_span = s->near_lags + RG_FAR_BATCH < s->n_lags ? s->near_lags + RG_FAR_BATCH : s->n_lags;
    return 0;
}

/* The file, open after its header (read into k, s, ...), or NULL with the reason in error. */
static FILE *open_kernel(const char *path, rg_kernel *k, file_shape *s, uint32_t *meta_bytes, uint64_t *checksum,
                         char *error, size_t error_size)
{
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        fail(error, error_size, "cannot be opened", path);
        return NULL;
    }
    int header = read_header(file, k, s, meta_bytes, checksum);
    if (header != 0) {
        fclose(file);
        fail(error, error_size, header_errors[-header], path);
        return NULL;
    }
    return file;
}

int rg_kernel_load(rg_kernel *k, const char *path, int near_only, char *error, size_t error_size)
{
    memset(k, 0, sizeof *k);
    file_shape s;
    uint64_t checksum;
    uint32_t meta_bytes;
    FILE *file = open_kernel(path, k, &s, &meta_bytes, &checksum, error, error_size);
    if (file == NULL) {
        return -1;
    }
    size_t n_time = (size_t)(s.n_lags * s.rank), n_space = (size_t)(s.rank * s.offsets * s.half * s.nodes);
    size_t n_rtime = (size_t)(s.n_lags * s.ref_rank), n_rspace = (size_t)(s.ref_rank * s.ref_nodes);
    size_t n_residues = (size_t)(s.offsets * s.nodes * s.nodes * s.poles * 2), n_pole_words = (size_t)(4 * s.poles);
    size_t words = n_time + n_space + n_rtime + n_rspace + n_residues + n_pole_words, body = words + meta_bytes / 4;
    float *payload = malloc(body * sizeof(float)); /* the arrays, then the metadata words (unused here) */
    int short_read = payload == NULL || read_exact(file, payload, body * sizeof(float));
    int trailing = !short_read && fgetc(file) != EOF;
    fclose(file);
    if (short_read || trailing) {
        free(payload);
        return fail(error, error_size, short_read ? "truncated arrays" : "unexpected bytes after the metadata", path);
    }
    if (payload_checksum((const uint32_t *)payload, body) != checksum) {
        free(payload);
        return fail(error, error_size, "arrays do not match their checksum (corrupt file)", path);
    }
    int64_t widest = s.offsets * s.half * s.nodes > s.ref_nodes ? s.offsets * s.half * s.nodes : s.ref_nodes;
    double *rows = malloc((size_t)(EXPAND_BLOCK * widest) * sizeof(double));
    if (!near_only) {
        k->support = padded_table((size_t)(s.offsets * s.nodes * s.nodes * s.n_lags));
        k->reference = padded_table((size_t)(s.ref_nodes * s.n_lags));
    }
    k->residues = malloc(n_residues * sizeof(double));
    k->poles = malloc((size_t)(2 * s.poles) * sizeof(double));
    k->powers = malloc((size_t)(2 * (RG_FAR_POWERS + 2) * 2 * s.poles) * sizeof(double)); /* and the real parts */
    k->near_support = padded_table((size_t)(s.offsets * s.nodes * s.nodes * s.near_lags));
    k->pole_support = padded_table((size_t)(s.offsets * s.nodes * s.nodes * (k->near_span - k->near_lags)));
    k->near_reference = padded_table((size_t)(s.ref_nodes * s.near_lags));
    if (rows == NULL || (!near_only && (k->support == NULL || k->reference == NULL)) || k->residues == NULL ||
        k->poles == NULL || k->powers == NULL || k->near_support == NULL || k->near_reference == NULL ||
        k->pole_support == NULL) {
        free(payload);
        free(rows);
        rg_kernel_free(k);
        return fail(error, error_size, "not enough memory for the expanded tables", path);
    }
    const float *reference_time = payload + n_time + n_space, *reference_space = reference_time + n_rtime;
    expand_support(k->near_support, s.near_lags, &s, payload, payload + n_time, rows);
    expand_reference(k->near_reference, s.near_lags, &s, reference_time, reference_space, rows);
    if (!near_only) {
        expand_support(k->support, s.n_lags, &s, payload, payload + n_time, rows);
        expand_reference(k->reference, s.n_lags, &s, reference_time, reference_space, rows);
    }
    k->table_support = near_only ? k->near_support : k->support;
    k->table_reference = near_only ? k->near_reference : k->reference;
    k->table_lags = near_only ? s.near_lags : s.n_lags;
    k->wide = rg_wide_vectors();
    const float *residues = payload + n_time + n_space + n_rtime + n_rspace;
    size_t pole_pairs = (size_t)(2 * s.poles), nn = (size_t)s.nodes;
    for (size_t n = 0; n < (size_t)s.offsets; n++) { /* [n][p][y] -> [n][y][p] */
        for (size_t p = 0; p < nn; p++) {
            for (size_t y = 0; y < nn; y++) {
                const float *from = residues + ((n * nn + p) * nn + y) * pole_pairs;
                double *to = k->residues + ((n * nn + y) * nn + p) * pole_pairs;
                for (size_t q = 0; q < pole_pairs; q++) {
                    to[q] = (double)from[q];
                }
            }
        }
    }
    memcpy(k->poles, residues + n_residues, (size_t)(2 * s.poles) * sizeof(double)); /* little-endian float64 */
    free(rows);
    free(payload);
    k->real_parts = k->powers + (RG_FAR_POWERS + 2) * 2 * s.poles;
    fill_powers(k);
    fill_pole_support(k);
    return 0;
}

int rg_kernel_peek_hash(const char *path, char *hash, char *error, size_t error_size)
{
    rg_kernel k;
    file_shape s;
    uint64_t checksum;
    uint32_t meta_bytes;
    FILE *file = open_kernel(path, &k, &s, &meta_bytes, &checksum, error, error_size);
    if (file == NULL) {
        return -1;
    }
    fclose(file);
    memcpy(hash, k.hash, RG_HASH_LENGTH + 1);
    return 0;
}

void rg_kernel_free(rg_kernel *k)
{
    free(k->support);
    free(k->reference);
    free(k->residues);
    free(k->poles);
    free(k->powers);
    k->powers = k->real_parts = NULL;
    free(k->near_support);
    free(k->near_reference);
    free(k->pole_support);
    k->pole_support = NULL;
    k->near_support = NULL;
    k->near_reference = NULL;
    k->support = NULL;
    k->reference = NULL;
    k->residues = NULL;
    k->poles = NULL;
}

void rg_pole_power(const double *pole, double samples, double *power)
{
    if (samples == 0.0 || samples == 1.0) { /* the step's own cases, without a library call */
        power[0] = samples == 0.0 ? 1.0 : pole[0];
        power[1] = samples == 0.0 ? 0.0 : pole[1];
        return;
    }
    double radius = hypot(pole[0], pole[1]), angle = atan2(pole[1], pole[0]);
    double magnitude = exp(samples * log(radius)), turn = fmod(samples * angle, 2.0 * 3.14159265358979323846);
    power[0] = magnitude * cos(turn);
    power[1] = magnitude * sin(turn);
}

void rg_bay_stencil(const rg_kernel *k, double x, int64_t *bay, int64_t *first, double w[4])
{
    double bay_coordinate = floor(x / k->spacing + 0.5);  /* bounded: the conversion must be defined */
    *bay = (int64_t)(fabs(bay_coordinate) < 1e18 ? bay_coordinate : copysign(1e18, bay_coordinate));
    double local = x - ((double)*bay - 0.5) * k->spacing;
    rg_stencil(local / k->node_step, k->nodes - 1, first, w);
}

double rg_kernel_evaluate(const rg_kernel *k, double x, double xi, int64_t lag)
{
    rg_point receiver = rg_point_at(k, x), source = rg_point_at(k, xi);
    return rg_point_value(k, lag, &receiver, &source);
}

/* ---- the kernels shared by the instances of a process ------------------------------------------ */
/* The lock around loading and releasing them: statically initialised, blocking, from the platform's own C
 * library or kernel (an SRW lock of KERNEL32 on Windows: no pthread DLL for the win64 binary). */
#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
static SRWLOCK kernel_lock = SRWLOCK_INIT;
#define LOCK_KERNEL() AcquireSRWLockExclusive(&kernel_lock)
#define UNLOCK_KERNEL() ReleaseSRWLockExclusive(&kernel_lock)
#else
#include <pthread.h>
static pthread_mutex_t kernel_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK_KERNEL() pthread_mutex_lock(&kernel_lock)
#define UNLOCK_KERNEL() pthread_mutex_unlock(&kernel_lock)
#endif
/* The shared kernels: a slot is free when it has no users. */
static struct {
    rg_kernel kernel;
    int near_only, users;
} shared[RG_SHARED_KERNELS];

/* The slot holding the kernel of this hash and near_only, or else a free one (users 0), or -1 if the table is full. */
static int slot_of(const char *hash, int near_only)
{
    int free_slot = -1;
    for (int i = 0; i < RG_SHARED_KERNELS; i++) {
        if (shared[i].users > 0 && shared[i].near_only == near_only && strcmp(shared[i].kernel.hash, hash) == 0) {
            return i;
        }
        if (shared[i].users == 0 && free_slot < 0) {
            free_slot = i;
        }
    }
    return free_slot;
}

const rg_kernel *rg_kernel_acquire(const char *path, const char *expected_hash, int near_only, char *error,
                                   size_t size)
{
    const rg_kernel *result = NULL;
    LOCK_KERNEL();
    int i = slot_of(expected_hash, near_only);
    if (i < 0) {
        snprintf(error, size, "kernel file %s: this process already shares %d kernels, the most it can", path,
                 RG_SHARED_KERNELS);
        UNLOCK_KERNEL();
        return NULL;
    }
    int loading = shared[i].users == 0;
    char hash[RG_HASH_LENGTH + 1];
    int readable = loading ? rg_kernel_load(&shared[i].kernel, path, near_only, error, size) == 0
                           : rg_kernel_peek_hash(path, hash, error, size) == 0;
    const char *found = loading ? shared[i].kernel.hash : hash;
    if (readable && strcmp(found, expected_hash) != 0) {
        snprintf(error, size, "kernel file %s was built for %.12s, this FMU expects %.12s", path, found,
                 expected_hash);
        readable = 0;
    }
    if (readable) {
        shared[i].users++;
        shared[i].near_only = near_only;
        result = &shared[i].kernel;
    } else if (loading) {
        rg_kernel_free(&shared[i].kernel);
    }
    UNLOCK_KERNEL();
    return result;
}

void rg_kernel_release(const rg_kernel *kernel)
{
    LOCK_KERNEL();
    for (int i = 0; i < RG_SHARED_KERNELS; i++) {
        if (&shared[i].kernel == kernel && shared[i].users > 0 && --shared[i].users == 0) {
            rg_kernel_free(&shared[i].kernel);
        }
    }
    UNLOCK_KERNEL();
}

int rg_kernels_acquire(const char *folder, int count, const char *const files[], const char *const hashes[],
                       int near_only, const rg_kernel *kernels[], char *error, size_t size)
{
    char path[4200];
    for (int i = 0; i < count; i++) {
        int written = snprintf(path, sizeof path, "%s%s", folder, files[i]);
        if (written < 0 || (size_t)written >= sizeof path) {
            snprintf(error, size, "resource path %s is too long", folder);
            kernels[i] = NULL;
        } else {
            kernels[i] = rg_kernel_acquire(path, hashes[i], near_only, error, size);
        }
        if (kernels[i] == NULL) {
            rg_kernels_release(i, kernels);
            return -1;
        }
    }
    return 0;
}

void rg_kernels_release(int count, const rg_kernel *const kernels[])
{
    for (int i = 0; i < count; i++) {
        rg_kernel_release(kernels[i]);
    }
}
