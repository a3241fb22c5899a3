/* railgreen native runtime: the RailContact state layout and its check (see contact_state.h). */
#include "contact_state.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

size_t rg_contact_state_size(int n, int inputs, int parameters, int64_t n_lags, size_t far_values, int defects)
{
    size_t contacts = (size_t)n, sources = contacts + (size_t)defects, ring = sources * (size_t)n_lags;
    size_t values = (size_t)parameters + RG_CONTACT_WHEEL_ARRAYS * contacts + 2 * (size_t)inputs * contacts + contacts +
                    RG_CONTACT_RAIL_ARRAYS * contacts + 2 + 16 * (size_t)defects + 2 * ring + 4 * sources + far_values;
    return RG_CONTACT_STATE_HEADER + sizeof(double) * values;
}

int rg_contact_state_check(const unsigned char *bytes, size_t size, int contract, int n, int inputs, int parameters,
                           int64_t n_lags, size_t far_values, int defects, const char *kernel_hash, char *why,
                           size_t why_size)
{
    size_t expected = rg_contact_state_size(n, inputs, parameters, n_lags, far_values, defects);
    if (size != expected) {
        snprintf(why, why_size, "FMU state rejected: %zu bytes, expected %zu", size, expected);
        return -1;
    }
    uint32_t words[4]; /* version, contract, contacts, n_lags */
    int64_t counters[3]; /* head, interval, steps_done */
    memcpy(words, bytes + 8, sizeof words);
    memcpy(counters, bytes + 8 + sizeof words, sizeof counters);
    const unsigned char *hash = bytes + 8 + sizeof words + sizeof counters + sizeof(int32_t);
    if (memcmp(bytes, RG_CONTACT_STATE_MAGIC, 8) != 0 || words[0] != RG_CONTACT_STATE_VERSION) {
        snprintf(why, why_size, "FMU state rejected: not a RailContact state of this version");
        return -1;
    }
    if (words[1] != (uint32_t)contract || words[2] != (uint32_t)n || words[3] != (uint32_t)n_lags ||
        memcmp(hash, kernel_hash, RG_CONTACT_HASH_LENGTH) != 0) {
        snprintf(why, why_size, "FMU state rejected: it belongs to another contract, kernel or number of contacts");
        return -1;
    }
    int finite = 1;
    for (size_t v = RG_CONTACT_STATE_HEADER; v + sizeof(double) <= size; v += sizeof(double)) {
        double value;
        memcpy(&value, bytes + v, sizeof value);
        finite &= isfinite(value) != 0;
    }
    if (!(finite && counters[0] >= 0 && counters[0] < n_lags && counters[1] >= 1 && counters[2] >= 0)) {
        snprintf(why, why_size, "FMU state rejected: non-finite values or counters out of range (corrupt state)");
        return -1;
    }
    return 0;
}
