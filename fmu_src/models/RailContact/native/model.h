/* The model behind the shared FMI layers (fmi/model_fmi2.c, model_state.c): RailContact. */
#ifndef MODEL_H
#define MODEL_H

#include "contact_model.h"
#include "model_state.h"

#endif
