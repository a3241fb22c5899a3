/*
 * railgreen native runtime: the functions every native model provides over its rg_model (declared once; each
 * model's header defines rg_model and includes this), which the shared FMI layers (model_fmi2.c, model_fmi3.c)
 * call, and the saved FMU states built on them (model_state.c): a state is the model's state bytes with their size.
 * Included by each model's header after its rg_model; why[RG_WHY_SIZE] says why if not RG_DONE.
 */
#ifndef MODEL_API_H
#define MODEL_API_H

#include <stddef.h>

/* A model on its loaded kernels (those of RG_KERNEL_FILES, in that order: the model's own kernel first), with the
 * start values; 0 on success. */
int rg_model_init(rg_model *m, const rg_kernel *const kernels[]);
void rg_model_free(rg_model *m);
/* Start values of all variables, not initialized: as a new instance. */
void rg_model_reset(rg_model *m);

/* Variables (rows of RG_VARIABLES): reals, flags (0/1), outputs; why[RG_WHY_SIZE] says why if not RG_DONE. */
rg_verdict rg_model_set_real(rg_model *m, const rg_variable *var, double value, char *why);
rg_verdict rg_model_set_flag(rg_model *m, const rg_variable *var, int value, char *why);
double rg_model_get_real(rg_model *m, const rg_variable *var);
int rg_model_get_flag(const rg_model *m, const rg_variable *var);
/* The order-th time derivative of an input at the current communication point, for the coming step (FMI 2.0
 * fmi2SetRealInputDerivatives); RG_KEPT: not taken, the next step refused. */
rg_verdict rg_model_set_derivative(rg_model *m, const rg_variable *var, int order, double value, char *why);

/* End initialization (the model starts): RG_REFUSED for parameters it cannot start with, RG_WARNED for start values
 * that contradict them. */
rg_verdict rg_model_exit_initialization(rg_model *m, char *why);
/* Advance by step_size s from current_time s (RG_WARNED: done, with a warning). */
rg_verdict rg_model_step(rg_model *m, double current_time, double step_size, char *why);

/* The state: its size, written into bytes[size], restored from bytes (checked first). */
size_t rg_model_state_size(const rg_model *m);
void rg_model_save(rg_model *m, unsigned char *bytes);
rg_verdict rg_model_check_state(const rg_model *m, const unsigned char *bytes, size_t size, char *why);
rg_verdict rg_model_restore(rg_model *m, const unsigned char *bytes, size_t size, char *why);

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
