/*
 * railgreen native runtime: saved FMU states, the same for every native model (model_state.c): a state is the
 * model's state bytes (rg_model_state_size, rg_model_save, rg_model_check_state, rg_model_restore) with their
 * size; the FMI layers hand it out as the opaque FMU state. Included by each model's model.h after its model.
 */
#ifndef MODEL_STATE_H
#define MODEL_STATE_H

#include <stddef.h>

/* A saved state as the FMI layers hand it out (an opaque FMU state; free() releases it). */
typedef struct {
    size_t size;
    unsigned char bytes[];
} rg_saved_state;

/* A new saved state of the model (NULL: out of memory), and back into it. */
rg_saved_state *rg_model_snapshot(rg_model *m);
rg_verdict rg_model_resume(rg_model *m, const rg_saved_state *saved, char *why);
/* Serialization: the size, the bytes into bytes[size], and a saved state from bytes (checked; NULL if refused). */
rg_verdict rg_saved_size(const rg_saved_state *saved, size_t *size, char *why);
rg_verdict rg_saved_serialize(const rg_saved_state *saved, unsigned char *bytes, size_t size, char *why);
rg_saved_state *rg_model_deserialize(const rg_model *m, const unsigned char *bytes, size_t size, char *why);

#endif
