/* railgreen native runtime: saved FMU states of any native model (see model_api.h), over its state bytes. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

static rg_saved_state *new_saved(size_t size)
{
    rg_saved_state *saved = malloc(sizeof(rg_saved_state) + size);
    if (saved != NULL) {
        saved->size = size;
    }
    return saved;
}

rg_saved_state *rg_model_snapshot(rg_model *m)
{
    rg_saved_state *saved = new_saved(rg_model_state_size(m));
    if (saved != NULL) {
        rg_model_save(m, saved->bytes);
    }
    return saved;
}

static rg_verdict no_state(char *why, const char *what)
{
    snprintf(why, RG_WHY_SIZE, "%s", what);
    return RG_REFUSED;
}

rg_verdict rg_model_resume(rg_model *m, const rg_saved_state *saved, char *why)
{
    return saved == NULL ? no_state(why, "FMU state rejected: null state")
                         : rg_model_restore(m, saved->bytes, saved->size, why);
}

rg_verdict rg_saved_size(const rg_saved_state *saved, size_t *size, char *why)
{
    if (saved == NULL) {
        return no_state(why, "no FMU state to measure (null state)");
    }
    *size = saved->size;
    return RG_DONE;
}

rg_verdict rg_saved_serialize(const rg_saved_state *saved, unsigned char *bytes, size_t size, char *why)
{
    if (saved == NULL || size < saved->size) {
        return no_state(why, saved == NULL ? "no FMU state to serialize (null state)"
                                           : "buffer too small for the serialized FMU state");
    }
    memcpy(bytes, saved->bytes, saved->size);
    return RG_DONE;
}

rg_saved_state *rg_model_deserialize(const rg_model *m, const unsigned char *bytes, size_t size, char *why)
{
    if (rg_model_check_state(m, bytes, size, why) != RG_DONE) {
        return NULL;
    }
    rg_saved_state *saved = new_saved(size);
    if (saved == NULL) {
        no_state(why, "not enough memory for the FMU state");
        return NULL;
    }
    memcpy(saved->bytes, bytes, size);
    return saved;
}
