/*
 * Per-step cost of a native RailTrack or RailContact FMU without a Python master: doStep + fmi2SetReal(inputs) +
 * fmi2GetReal(w) (with NATIVE_STEP_OUTPUTS=all in the environment: every output) in a C loop, linked with the FMU's own sources/ (see bench_fmu_step.py, bench_train.py; compiled
 * with -DRG_CONFIG_HEADER naming the FMU's generated header, RailTrack's by default).
 *
 *     native_step RESOURCE_FOLDER DT WARMUP STEPS SPEED SPACING FREQUENCY [X0...]    -> prints "<us per step>"
 *
 * Contact i starts at X0[i] (m; without them at -1 - SPACING i) and moves at SPEED (m/s). Of the inputs, those the
 * FMU has are set: x[i], v[i] = SPEED, F[i] = 1e5 (1 + 0.1 sin(2 pi FREQUENCY t)) N (RailTrack); a RailContact FMU
 * gets a rail roughness sine of RAIL_ROUGHNESS m at wavelength SPEED / FREQUENCY, its other inputs left at 0 (the
 * vehicle at rest in its equilibrium). The first WARMUP steps (the contacts already moving) are not timed: time the
 * steady state.
 */
#define _XOPEN_SOURCE 700 /* realpath */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#ifndef RG_CONFIG_HEADER
#define RG_CONFIG_HEADER "railtrack_config.h"
#endif
#include RG_CONFIG_HEADER

#define RAIL_ROUGHNESS 5e-6 /* m: the RailContact FMU's roughness amplitude (its Hertz contact stays closed) */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env, (void)status, (void)category;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] ", name);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

/* The value reference of the variable `prefix` (i < 0) or `prefix`[i + 1]; -1 if the FMU has none. */
static long vr_of(const char *prefix, int i)
{
    char name[32];
    snprintf(name, sizeof name, i < 0 ? "%s" : "%s[%d]", prefix, i + 1);
    for (unsigned vr = 0; vr < RG_N_VARIABLES; vr++) {
        if (strcmp(RG_VARIABLES[vr].name, name) == 0) {
            return (long)vr;
        }
    }
    return -1;
}

/* The inputs among F, x, v the FMU has, per contact: their value references (in[]) and how to set each (kind[]). */
enum { FORCE, POSITION, SPEED };
static int input_refs(fmi2ValueReference *in, int *kind, int *contact)
{
    static const char *names[] = {"F", "x", "v"};
    int count = 0;
    for (int i = 0; i < RG_CONTACTS; i++) {
        for (int k = FORCE; k <= SPEED; k++) {
            long vr = vr_of(names[k], i);
            if (vr >= 0 && RG_VARIABLES[vr].causality == RG_INPUT) {
                in[count] = (fmi2ValueReference)vr;
                kind[count] = k;
                contact[count++] = i;
            }
        }
    }
    return count;
}

static void inputs(double t, double speed, double frequency, const double *x0, int count, const int *kind,
                   const int *contact, double *values)
{
    for (int e = 0; e < count; e++) {
        values[e] = kind[e] == FORCE      ? 1e5 * (1 + 0.1 * sin(2 * 3.14159265358979323846 * frequency * t))
                    : kind[e] == POSITION ? x0[contact[e]] + speed * t
                                          : speed;
    }
}

/* Set a parameter the FMU has (RailContact's roughness), before initialization. */
static void set_parameter(fmi2Component c, const char *name, double value)
{
    long vr = vr_of(name, -1);
    if (vr >= 0) {
        fmi2ValueReference ref = (fmi2ValueReference)vr;
        fmi2SetReal(c, &ref, 1, &value);
    }
}

int main(int argc, char **argv)
{
    if (argc != 8 && argc != 8 + RG_CONTACTS) {
        fprintf(stderr, "usage: %s RESOURCE_FOLDER DT WARMUP STEPS SPEED SPACING FREQUENCY [X0 x %d]\n", argv[0],
                RG_CONTACTS);
        return 2;
    }
    char folder[4096], uri[4200];
    if (realpath(argv[1], folder) == NULL) { /* a file: URI needs the absolute path */
        fprintf(stderr, "resource folder %s not found\n", argv[1]);
        return 2;
    }
    snprintf(uri, sizeof uri, "file://%s", folder);
    double dt = atof(argv[2]), speed = atof(argv[5]), spacing = atof(argv[6]), frequency = atof(argv[7]);
    int warmup = atoi(argv[3]), steps = atoi(argv[4]);
    double x0[RG_CONTACTS];
    for (int i = 0; i < RG_CONTACTS; i++) {
        x0[i] = argc > 8 ? atof(argv[8 + i]) : -1.0 - spacing * i;
    }
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, RG_GUID, uri, &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        return 1;
    }
    fmi2ValueReference in[3 * RG_CONTACTS], out[RG_N_VARIABLES];
    int kind[3 * RG_CONTACTS], contact[3 * RG_CONTACTS], count = input_refs(in, kind, contact);
    double values[3 * RG_CONTACTS], w[RG_N_VARIABLES], sink = 0.0;
    const char *read = getenv("NATIVE_STEP_OUTPUTS");
    int every = read != NULL && strcmp(read, "all") == 0, n_out = 0;
    for (unsigned vr = 0; every && vr < RG_N_VARIABLES; vr++) {
        if (RG_VARIABLES[vr].causality == RG_OUTPUT) {
            out[n_out++] = (fmi2ValueReference)vr;
        }
    }
    for (int i = 0; !every && i < RG_CONTACTS; i++) {
        out[n_out++] = (fmi2ValueReference)vr_of("w", i);
    }
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    set_parameter(c, "roughness_amplitude", RAIL_ROUGHNESS);
    set_parameter(c, "roughness_wavelength", speed / frequency);
    fmi2EnterInitializationMode(c);
    inputs(0.0, speed, frequency, x0, count, kind, contact, values);
    fmi2SetReal(c, in, (size_t)count, values);
    if (fmi2ExitInitializationMode(c) > fmi2Warning) {
        return 1;
    }
    struct timespec start, end;
    for (int k = 0; k < warmup + steps; k++) {
        if (k == warmup) {
            clock_gettime(CLOCK_MONOTONIC, &start);
        }
        int failed = fmi2DoStep(c, k * dt, dt, fmi2True) != fmi2OK;
        inputs((k + 1) * dt, speed, frequency, x0, count, kind, contact, values);
        failed |= fmi2SetReal(c, in, (size_t)count, values) != fmi2OK;
        failed |= fmi2GetReal(c, out, (size_t)n_out, w) != fmi2OK;
        if (failed) {
            return 1;
        }
        sink += w[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &end);
    double seconds = (double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec);
    printf("%.3f %.6g\n", seconds / steps * 1e6, sink / steps);
    fmi2FreeInstance(c);
    return 0;
}
