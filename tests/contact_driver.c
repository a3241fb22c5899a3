/*
 * A plain-C master for the native RailContact FMU, compiled with the FMU's own sources/ under AddressSanitizer
 * and UBSan: a vehicle-like input history (attachment, wheel or suspension motion by contract, 1 ms steps over a
 * roughness table), states saved, serialized and restored, reset, refusals (a NaN input, a fixed parameter after
 * initialization, a fractional step, a corrupt state, invalid parameters).
 *
 *     contact_driver RESOURCE_FOLDER STEPS
 *     contact_driver RESOURCE_FOLDER STEPS --time
 *
 * Prints the logger's messages and "F <values>" lines (every output read and checked finite at each); exits 0 only
 * if every call returned what it should. With --time (compiled without sanitizers) it only steps, every wheel
 * carrying the FMU's wheel profile if it has one: "us per step <least of 3 runs of STEPS steps>" (each step with its
 * inputs set and F[1] read, after 10 untimed steps).
 */
#include "railcontact_config.h"
#include "driver_common.h"

#include <time.h>

#define STEP 1e-3

/* The contract's inputs at time t (s): contacts at 40 m/s, 2.5 m apart; the vehicle's motion a 6 Hz bounce. */
static void set_inputs(fmi2Component c, double t)
{
    char name[32];
    double bounce = 1e-4 * sin(2 * 3.14159265358979323846 * 6 * t), rate = 1e-4 * 2 * 3.14159265358979323846 * 6;
    for (int i = 1; i <= RG_CONTACTS; i++) {
        const char *names[] = {"x", "v", "za", "vza", "z", "vz", "S"};
        double values[] = {40.0 * t - 2.5 * (i - 1), 40.0, bounce, rate * cos(12 * 3.14159265358979323846 * t),
                           bounce, rate, 60000.0 + 1e3 * bounce / 1e-4};
        for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
            snprintf(name, sizeof name, "%s[%d]", names[k], i);
            for (unsigned vr = 0; vr < RG_N_VARIABLES; vr++) {
                if (strcmp(RG_VARIABLES[vr].name, name) == 0 && RG_VARIABLES[vr].causality == RG_INPUT) {
                    set_real(c, name, values[k]);
                }
            }
        }
    }
}

/* Every output (the sleepers' too, where the FMU has them) is read and finite. */
static void expect_finite_outputs(fmi2Component c)
{
    for (fmi2ValueReference vr = 0; vr < RG_N_VARIABLES; vr++) {
        double value = NAN;
        if (RG_VARIABLES[vr].causality == RG_OUTPUT) {
            expect(fmi2GetReal(c, &vr, 1, &value) == fmi2OK && isfinite(value), RG_VARIABLES[vr].name);
        }
    }
}

static double run_steps(fmi2Component c, int k0, int steps, int print)
{
    double force = NAN;
    for (int k = k0; k < k0 + steps; k++) {
        set_inputs(c, k * STEP);
        expect(fmi2DoStep(c, k * STEP, STEP, fmi2True) == fmi2OK, "doStep");
        force = get_real(c, "F[1]");
        if (print) {
            printf("F %d %.17g %.17g\n", k + 1, force, get_real(c, "w[1]"));
            expect_finite_outputs(c);
        }
    }
    return force;
}

/* An instance started at t = 0; every_wheel: each wheel_profile[i] the FMU has set true. */
static fmi2Component start(const char *uri, int every_wheel)
{
    fmi2Component c = instantiate_for_initialization(uri);
    set_inputs(c, 0.0);
    for (fmi2ValueReference vr = 0; every_wheel && vr < RG_N_VARIABLES; vr++) {
        fmi2Boolean carried = fmi2True;
        if (strncmp(RG_VARIABLES[vr].name, "wheel_profile[", 14) == 0) {
            expect(fmi2SetBoolean(c, &vr, 1, &carried) == fmi2OK, RG_VARIABLES[vr].name);
        }
    }
    expect(isfinite(get_real(c, "F[1]")), "outputs in initialization mode");
    fmi2Status entered = fmi2ExitInitializationMode(c); /* a start that loads a defective sleeper is warned of */
    expect(entered == fmi2OK || entered == fmi2Warning, "exit init");
    return c;
}

/* Saved, copied through serialization, restored: the same forces; a corrupt state refused. */
static void check_states(fmi2Component c, int k0)
{
    fmi2FMUstate saved = NULL, copy = NULL;
    size_t size = 0;
    expect(fmi2GetFMUstate(c, &saved) == fmi2OK, "get state");
    double first = run_steps(c, k0, 5, 0);
    expect(fmi2SerializedFMUstateSize(c, saved, &size) == fmi2OK && size > 0, "state size");
    char *bytes = malloc(size);
    expect(fmi2SerializeFMUstate(c, saved, bytes, size) == fmi2OK, "serialize");
    expect(fmi2DeSerializeFMUstate(c, bytes, size, &copy) == fmi2OK, "deserialize");
    expect(fmi2SetFMUstate(c, copy) == fmi2OK, "set state");
    expect(run_steps(c, k0, 5, 0) == first, "a restored state repeats the steps exactly");
    bytes[size - 1] ^= 0x7f; /* a far-field value's top byte: not finite or another number */
    bytes[size / 2] = (char)0xff;
    fmi2FMUstate bad = NULL;
    expect(fmi2DeSerializeFMUstate(c, bytes, size - 8, &bad) == fmi2Error && bad == NULL, "truncated state refused");
    free(bytes);
    fmi2FreeFMUstate(c, &saved);
    fmi2FreeFMUstate(c, &copy);
}

static void check_refusals(fmi2Component c, int k0)
{
    fmi2ValueReference x = vr_of("x[1]"), mass = vr_of("mass");
    double nan = NAN, value = 1000.0;
    expect(fmi2SetReal(c, &x, 1, &nan) == fmi2Warning, "NaN position kept with a warning");
    expect(fmi2DoStep(c, k0 * STEP, STEP, fmi2True) == fmi2Error, "step after a NaN position refused");
    expect(fmi2SetReal(c, &mass, 1, &value) == fmi2Error, "fixed parameter after initialization refused");
    expect(fmi2DoStep(c, k0 * STEP, 1e-5, fmi2True) == fmi2Error, "a step of 0.4 kernel dt refused");
    fmi2Integer order = 1;
    expect(fmi2SetRealInputDerivatives(c, &x, 1, &order, &value) == fmi2Error, "input derivatives refused");
}

/* The least wall time of 3 runs of `steps` steps after 10 untimed ones, us per step. */
static double time_steps(fmi2Component c, int steps)
{
    double least = INFINITY;
    run_steps(c, 0, 10, 0);
    for (int run = 0; run < 3; run++) {
        struct timespec begin, end;
        clock_gettime(CLOCK_MONOTONIC, &begin);
        run_steps(c, 10 + run * steps, steps, 0);
        clock_gettime(CLOCK_MONOTONIC, &end);
        least = fmin(least, ((double)(end.tv_sec - begin.tv_sec) * 1e6 + (double)(end.tv_nsec - begin.tv_nsec) / 1e3) / steps);
    }
    return least;
}

int main(int argc, char **argv)
{
    int timing = argc == 4 && strcmp(argv[3], "--time") == 0;
    if (argc != 3 && !timing) {
        fprintf(stderr, "usage: %s RESOURCE_FOLDER STEPS [--time]\n", argv[0]);
        return 2;
    }
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s", argv[1]);
    int steps = atoi(argv[2]);
    fmi2Component c = start(uri, timing);
    if (timing) {
        printf("us per step %.3f\n", time_steps(c, steps));
        fmi2FreeInstance(c);
        return failures != 0;
    }
    run_steps(c, 0, steps, 1);
    check_states(c, steps);
    check_refusals(c, steps + 5);
    expect(fmi2Reset(c) == fmi2OK, "reset");
    fmi2ValueReference mass = vr_of("mass");
    double negative = -1.0;
    expect(fmi2SetReal(c, &mass, 1, &negative) == fmi2OK, "a parameter before initialization is taken");
    expect(fmi2ExitInitializationMode(c) == fmi2Error, "invalid parameters refused at the end of initialization");
    fmi2FreeInstance(c);
    printf("OK: %d failure(s)\n", failures);
    return failures != 0;
}
