/*
 * A plain-C master for the native RailTrack FMU, compiled together with the FMU's own sources/ (and,
 * in the sanitizer test, with AddressSanitizer + UBSan): a test simulation through the FMI 2.0 API
 * with states, reset, the delayed-input mode, bad inputs and input derivatives.
 *
 *     native_driver RESOURCE_FOLDER DT STEPS
 *
 * Prints the logger's messages and "w <values>" lines; exits 0 only if every call returned what it should.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "railtrack_config.h"
#include "driver_common.h"

static void set_boolean(fmi2Component c, const char *name, int value)
{
    fmi2ValueReference vr = vr_of(name);
    fmi2Boolean b = value ? fmi2True : fmi2False;
    expect(fmi2SetBoolean(c, &vr, 1, &b) == fmi2OK, name);
}

/* Moving harmonic force on contact 1 (40 m/s, 772 Hz), the others 2.5 m behind with a constant force. */
static void set_inputs(fmi2Component c, double t)
{
    char name[32];
    for (int i = 1; i <= RG_CONTACTS; i++) {
        snprintf(name, sizeof name, "F[%d]", i);
        set_real(c, name, i == 1 ? 1e5 * (1 + 0.1 * sin(2 * 3.14159265358979323846 * 772 * t)) : 8e4);
        snprintf(name, sizeof name, "x[%d]", i);
        set_real(c, name, -1.0 + 40.0 * t - 2.5 * (i - 1));
        snprintf(name, sizeof name, "v[%d]", i);
        set_real(c, name, 40.0);
    }
}

static double run_steps(fmi2Component c, double dt, int k0, int steps, int print)
{
    double last = 0.0;
    for (int k = k0; k < k0 + steps; k++) {
        expect(fmi2DoStep(c, k * dt, dt, fmi2True) == fmi2OK, "doStep");
        set_inputs(c, (k + 1) * dt);
        last = get_real(c, "w[1]");
        if (print) {
            printf("w %d %.17g %.17g %.17g\n", k + 1, last, get_real(c, "w_pred[1]"), get_real(c, "C0[1]"));
        }
    }
    return last;
}

static fmi2Component start(const char *uri, int delayed)
{
    fmi2Component c = instantiate_for_initialization(uri);
    set_boolean(c, "delayed_inputs", delayed);
    set_inputs(c, 0.0);
    expect(fmi2ExitInitializationMode(c) == fmi2OK, "exit init");
    return c;
}

static void check_states(fmi2Component c, const char *uri, double dt, int steps)
{
    fmi2FMUstate saved = NULL, copy = NULL;
    size_t size = 0;
    expect(fmi2GetFMUstate(c, &saved) == fmi2OK, "get state");
    expect(fmi2SerializedFMUstateSize(c, saved, &size) == fmi2OK && size > 0, "state size");
    fmi2Byte *bytes = malloc(size);
    expect(fmi2SerializeFMUstate(c, saved, bytes, size) == fmi2OK, "serialize");
    double once = run_steps(c, dt, steps, steps, 0);
    expect(fmi2SetFMUstate(c, saved) == fmi2OK, "set state");
    expect(run_steps(c, dt, steps, steps, 0) == once, "restored state continues bit-identically");
    fmi2Component other = start(uri, 0);
    expect(fmi2DeSerializeFMUstate(other, bytes, size, &copy) == fmi2OK, "deserialize");
    expect(fmi2SetFMUstate(other, copy) == fmi2OK, "set deserialized state");
    expect(run_steps(other, dt, steps, steps, 0) == once, "deserialized state continues bit-identically");
    fmi2FMUstate rejected = NULL;
    expect(fmi2DeSerializeFMUstate(other, bytes, size - 8, &rejected) == fmi2Error && rejected == NULL,
           "truncated state refused");
    bytes[0] ^= 0x55;
    expect(fmi2DeSerializeFMUstate(other, bytes, size, &rejected) == fmi2Error, "bad magic refused");
    expect(fmi2FreeFMUstate(c, &saved) == fmi2OK && fmi2FreeFMUstate(other, &copy) == fmi2OK, "free states");
    free(bytes);
    fmi2FreeInstance(other);
}

static void check_bad_inputs(fmi2Component c, double dt)
{
    expect(fmi2DoStep(c, 0.0, 1.5 * dt, fmi2True) == fmi2Error, "fractional step refused");
    expect(fmi2DoStep(c, 0.0, -dt, fmi2True) == fmi2Error, "negative step refused");
    expect(fmi2DoStep(c, 0.0, NAN, fmi2True) == fmi2Error, "NaN step refused");
    fmi2ValueReference force = vr_of("F[1]");
    double nan = NAN;
    expect(fmi2SetReal(c, &force, 1, &nan) == fmi2Warning, "NaN force kept with a warning");  /* next step refused */
    expect(fmi2DoStep(c, 0.0, dt, fmi2True) == fmi2Error, "step after a NaN force refused");
    expect(fmi2DoStep(c, 0.0, dt, fmi2True) == fmi2OK, "carries on afterwards");
    fmi2ValueReference w = vr_of("w[1]"), past_end = RG_N_VARIABLES;
    double value = 1.0;
    expect(fmi2SetReal(c, &w, 1, &value) == fmi2Error, "setting an output refused");
    expect(fmi2GetReal(c, &past_end, 1, &value) == fmi2Error, "unknown value reference refused");
    fmi2String unknown[] = {"noSuchCategory"};
    expect(fmi2SetDebugLogging(c, fmi2True, 1, unknown) == fmi2Error, "unknown log category refused");
    expect(fmi2CancelStep(c) == fmi2Error, "cancel step refused");
}

/* fmi2SetRealInputDerivatives: x and F move by theirs over the next step (x not at v), then x at v again; the
 * refusals; fmi2GetRealOutputDerivatives stays refused. */
static void check_derivatives(fmi2Component c, double dt)
{
    fmi2ValueReference x = vr_of("x[1]"), w = vr_of("w[1]"), past_end = RG_N_VARIABLES;
    fmi2ValueReference both[2] = {x, vr_of("F[1]")};
    fmi2Integer first[2] = {1, 1}, second = 2;
    double rates[2] = {10.0, 2e6}, nan = NAN, value = 0.0;
    double x0 = get_real(c, "x[1]"), f0 = get_real(c, "F[1]"), v = get_real(c, "v[1]"), h = 4 * dt;
    expect(v != 0.0, "the contact moves");
    expect(fmi2SetRealInputDerivatives(c, both, 2, first, rates) == fmi2OK, "input derivatives taken");
    expect(fmi2DoStep(c, 0.0, h, fmi2True) == fmi2OK, "step with input derivatives");
    double x1 = get_real(c, "x[1]");
    expect(x1 == x0 + 10.0 * h, "x moved by its derivative (not at v)");
    expect(get_real(c, "F[1]") == f0 + 2e6 * h, "F moved by its derivative");
    expect(isfinite(get_real(c, "w[1]")), "w after a step with derivatives");
    expect(fmi2DoStep(c, h, dt, fmi2True) == fmi2OK, "step without derivatives");
    expect(get_real(c, "x[1]") == x1 + v * dt && get_real(c, "F[1]") == f0 + 2e6 * h, "then x at v, F held");
    expect(fmi2SetRealInputDerivatives(c, &x, 1, &second, rates) == fmi2Error, "second derivative refused");
    expect(fmi2SetRealInputDerivatives(c, &w, 1, first, rates) == fmi2Error, "derivative of an output refused");
    expect(fmi2SetRealInputDerivatives(c, &past_end, 1, first, rates) == fmi2Error, "unknown reference refused");
    expect(fmi2SetRealInputDerivatives(c, &x, 1, first, &nan) == fmi2Warning, "NaN derivative kept with a warning");
    expect(fmi2DoStep(c, 0.0, dt, fmi2True) == fmi2Error, "step after a NaN derivative refused");
    expect(fmi2GetRealOutputDerivatives(c, &w, 1, first, &value) == fmi2Error, "output derivatives refused");
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s RESOURCE_FOLDER DT STEPS\n", argv[0]);
        return 2;
    }
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s", argv[1]);
    double dt = atof(argv[2]);
    int steps = atoi(argv[3]);
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    expect(fmi2Instantiate("bad", fmi2CoSimulation, "{wrong}", uri, &callbacks, fmi2False, fmi2False) == NULL,
           "wrong GUID refused");
    expect(fmi2Instantiate("bad", fmi2CoSimulation, RG_GUID, "file:///no/such/folder", &callbacks, fmi2False,
                           fmi2False) == NULL, "missing kernel refused");
    fmi2Component c = start(uri, 0);
    run_steps(c, dt, 0, steps, 1);
    check_states(c, uri, dt, steps);
    check_bad_inputs(c, dt);
    check_derivatives(c, dt);
    expect(fmi2Reset(c) == fmi2OK, "reset");
    expect(fmi2EnterInitializationMode(c) == fmi2OK, "enter init after reset");
    set_boolean(c, "delayed_inputs", 1);
    set_inputs(c, 0.0);
    expect(fmi2ExitInitializationMode(c) == fmi2OK, "exit init after reset");
    run_steps(c, dt, 0, steps, 1);  /* delayed mode: one kernel step per communication step */
    expect(fmi2DoStep(c, steps * dt, 2 * dt, fmi2True) == fmi2Error, "delayed mode refuses 2 dt");
    fmi2ValueReference x = vr_of("x[1]");
    fmi2Integer first = 1;
    double rate = 1.0;
    expect(fmi2SetRealInputDerivatives(c, &x, 1, &first, &rate) == fmi2Error, "delayed mode refuses derivatives");
    expect(fmi2Terminate(c) == fmi2OK, "terminate");
    fmi2FreeInstance(c);
    printf("%s: %d failure(s)\n", failures ? "FAILED" : "OK", failures);
    return failures ? 1 : 0;
}
