/*
 * railgreen native runtime: what a RailTrack FMU variable is. The variables themselves are listed in
 * the generated railtrack_config.h, from the same Python list (fmu_src/railtrack_variables.py) that
 * generates modelDescription.xml; the value reference of a variable is its position in that list.
 */
#ifndef RAILTRACK_VARIABLES_H
#define RAILTRACK_VARIABLES_H

typedef enum { RG_REAL, RG_BOOLEAN } rg_kind;
typedef enum { RG_PARAMETER, RG_INPUT, RG_OUTPUT } rg_causality;

/* The instance field a variable reads or writes (Variable.attribute in railtrack_variables.py). */
typedef enum {
    RG_ATTR_START_STATIC,
    RG_ATTR_CROSS_COUPLING,
    RG_ATTR_DELAYED_INPUTS,
    RG_ATTR_X_OBS,
    RG_ATTR_F,
    RG_ATTR_X,
    RG_ATTR_V,
    RG_ATTR_W,        /* displacements: contacts, then observers */
    RG_ATTR_COUPLING  /* (w_pred, C0, C1) per contact, interleaved */
} rg_attribute;

typedef struct {
    const char *name;
    rg_kind kind;
    rg_causality causality;
    rg_attribute attribute;
    int index;    /* element of the attribute, -1 for a scalar */
    double start; /* start value (Booleans: 0 or 1); unused for outputs */
} rg_variable;

#endif
