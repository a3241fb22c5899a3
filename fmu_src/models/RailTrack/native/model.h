/* The model behind the shared FMI layers (fmi/model_fmi2.c, model_fmi3.c, model_state.c; its header includes model_api.h): RailTrack. */
#ifndef MODEL_H
#define MODEL_H

#include "rail_model.h"

#endif
