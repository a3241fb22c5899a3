/*
 * Per-step cost of a native RailTrack FMU without a Python master: doStep + fmi2SetReal(F, x) +
 * fmi2GetReal(w) in a C loop, linked with the FMU's own sources/ (see bench_fmu_step.py).
 *
 *     native_step RESOURCE_FOLDER DT WARMUP STEPS SPEED SPACING FREQUENCY    -> prints "<us per step>"
 *
 * The first WARMUP steps (the contacts already moving) are not timed: time the steady state.
 */
#define _XOPEN_SOURCE 700 /* realpath */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "railtrack_config.h"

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

static fmi2ValueReference vr_of(const char *prefix, int i)
{
    char name[32];
    snprintf(name, sizeof name, "%s[%d]", prefix, i + 1);
    for (unsigned vr = 0; vr < RG_N_VARIABLES; vr++) {
        if (strcmp(RG_VARIABLES[vr].name, name) == 0) {
            return vr;
        }
    }
    fprintf(stderr, "no variable %s\n", name);
    exit(2);
}

static void inputs(double t, double speed, double spacing, double frequency, double *values)
{
    for (int i = 0; i < RG_CONTACTS; i++) {
        values[i] = 1e5 * (1 + 0.1 * sin(2 * 3.14159265358979323846 * frequency * t));
        values[RG_CONTACTS + i] = -1.0 + speed * t - spacing * i;
    }
}

int main(int argc, char **argv)
{
    if (argc != 8) {
        fprintf(stderr, "usage: %s RESOURCE_FOLDER DT WARMUP STEPS SPEED SPACING FREQUENCY\n", argv[0]);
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
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, RG_GUID, uri, &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        return 1;
    }
    fmi2ValueReference in[2 * RG_CONTACTS], out[RG_CONTACTS];
    double values[2 * RG_CONTACTS], w[RG_CONTACTS], sink = 0.0;
    for (int i = 0; i < RG_CONTACTS; i++) {
        in[i] = vr_of("F", i);
        in[RG_CONTACTS + i] = vr_of("x", i);
        out[i] = vr_of("w", i);
    }
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    inputs(0.0, speed, spacing, frequency, values);
    fmi2SetReal(c, in, 2 * RG_CONTACTS, values);
    fmi2ExitInitializationMode(c);
    struct timespec start, end;
    for (int k = 0; k < warmup + steps; k++) {
        if (k == warmup) {
            clock_gettime(CLOCK_MONOTONIC, &start);
        }
        int failed = fmi2DoStep(c, k * dt, dt, fmi2True) != fmi2OK;
        inputs((k + 1) * dt, speed, spacing, frequency, values);
        failed |= fmi2SetReal(c, in, 2 * RG_CONTACTS, values) != fmi2OK;
        failed |= fmi2GetReal(c, out, RG_CONTACTS, w) != fmi2OK;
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
