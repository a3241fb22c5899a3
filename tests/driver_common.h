/*
 * What the plain-C test masters share (tests/native_driver.c, contact_driver.c): the logger, expectations, and
 * variable access by name through the model's generated table (RG_VARIABLES: include its config header first).
 */
#ifndef DRIVER_COMMON_H
#define DRIVER_COMMON_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static int failures = 0; /* expectations not met */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    printf("log [%s] %d %s: %s\n", name, (int)status, category, text);
}

static void expect(int ok, const char *what)
{
    if (!ok) {
        printf("FAILED: %s\n", what);
        failures++;
    }
}

static fmi2ValueReference vr_of(const char *name)
{
    for (unsigned vr = 0; vr < RG_N_VARIABLES; vr++) {
        if (strcmp(RG_VARIABLES[vr].name, name) == 0) {
            return vr;
        }
    }
    printf("FAILED: no variable %s\n", name);
    exit(2);
}

static void set_real(fmi2Component c, const char *name, double value)
{
    fmi2ValueReference vr = vr_of(name);
    expect(fmi2SetReal(c, &vr, 1, &value) == fmi2OK, name);
}

static double get_real(fmi2Component c, const char *name)
{
    fmi2ValueReference vr = vr_of(name);
    double value = NAN;
    expect(fmi2GetReal(c, &vr, 1, &value) == fmi2OK, name);
    return value;
}

/* An instance of the FMU at uri (file:// resources) in initialization mode (exits the program if none). */
static fmi2Component instantiate_for_initialization(const char *uri)
{
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("rail", fmi2CoSimulation, RG_GUID, uri, &callbacks, fmi2False, fmi2False);
    expect(c != NULL, "instantiate");
    if (c == NULL) {
        exit(1);
    }
    expect(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    expect(fmi2EnterInitializationMode(c) == fmi2OK, "enter init");
    return c;
}

#endif
