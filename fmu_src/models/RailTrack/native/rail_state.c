/* railgreen native runtime: the RailTrack state layout and its check (see rail_state.h). */
#include "rail_state.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define LONGEST_RAMP 9007199254740992.0 /* RG_LONGEST_RAMP of rail_stream.h: 2^53 */

size_t rg_state_size(int n, int k, int64_t n_lags, size_t far_values)
{
    size_t ring = (size_t)n * (size_t)n_lags;
    return sizeof(rg_state_header) + sizeof(double) * (2 * ring + 17 * (size_t)n + 1 + (size_t)k + far_values);
}

static const char *header_problem(const unsigned char *bytes, size_t size, int n, int k, int sleepers,
                                  int64_t n_lags, size_t far_values, const char *kernel_hash)
{
    rg_state_header h;
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, RG_STATE_MAGIC, 8) != 0) {
        return "not a railgreen state (bad magic)";
    }
    if (h.version != RG_STATE_VERSION) {
        return "state version differs from this runtime's";
    }
    if (h.contacts != (uint32_t)n || h.observers != (uint32_t)k || h.n_lags != n_lags ||
        h.fast != (uint32_t)(far_values > 0) || h.sleepers != sleepers ||
        memcmp(h.kernel, kernel_hash, RG_STATE_HASH_LENGTH) != 0) {
        return "state belongs to another kernel, method or number of contacts/observers/sleepers";
    }
    if (h.head < 0 || h.head >= h.n_lags || h.interval < 1 || (double)h.interval > LONGEST_RAMP || h.steps_done < 0) {
        return "state counters out of range (corrupt state)";
    }
    for (size_t at = sizeof h; at < size; at += sizeof(double)) {
        double value;
        memcpy(&value, bytes + at, sizeof value);
        if (!isfinite(value)) {
            return "non-finite values (corrupt state)";
        }
    }
    size_t flags = size - sizeof(double) * (far_values + 3 * (size_t)n); /* the input-derivative flags [3][n] */
    for (size_t at = flags; at < flags + sizeof(double) * 3 * (size_t)n; at += sizeof(double)) {
        double value;
        memcpy(&value, bytes + at, sizeof value);
        if (value != 0.0 && value != 1.0) {
            return "input-derivative flags other than 0 and 1 (corrupt state)";
        }
    }
    return NULL;
}

int rg_state_check(const unsigned char *bytes, size_t size, int n, int k, int sleepers, int64_t n_lags,
                   size_t far_values, const char *kernel_hash, char *why, size_t why_size)
{
    size_t expected = rg_state_size(n, k, n_lags, far_values);
    if (size != expected) {
        snprintf(why, why_size, "FMU state rejected: %zu bytes, expected %zu", size, expected);
        return -1;
    }
    const char *problem = header_problem(bytes, size, n, k, sleepers, n_lags, far_values, kernel_hash);
    if (problem != NULL) {
        snprintf(why, why_size, "FMU state rejected: %s", problem);
        return -1;
    }
    return 0;
}
