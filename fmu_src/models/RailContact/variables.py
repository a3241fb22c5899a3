"""The RailContact FMU's variables for each contract: defined once, read by the slave and the model-description
generator. Value references are the positions in this list."""

from __future__ import annotations

from ....contact import CONTRACT_INPUTS, CONTRACT_OUTPUTS
from ....kernel import SLEEPER_QUANTITIES
from ....contact_model import LIMITS, LONGEST_MAX_STEP, PARAMETER_DEFAULTS, PARAMETERS, Table, wheel_profile_defaults
from ...fmi.quantities import sleeper_variables
from ...fmi.variables import Variable

KERNEL_FILE = "kernel.bin"  # resources/: the kernel
CONFIG_FILE = "railcontact.json"  # resources/: contract, contacts, initial positions, kernel hash, method
ROUGHNESS_FILE = "roughness.csv"  # resources/: the rail-fixed roughness table, if one was given
WHEEL_ROUGHNESS_FILE = "wheel_roughness.csv"  # resources/: the wheel profile, if one was given

_PARAMETERS = {
    "mass": ("kg", "unsprung mass of each wheel carried by the rail side (hertz: the wheel mass of the interface "
                   "model that predicts the wheel's motion within a step; 0: linear extrapolation with vz)"),
    "static_load": ("N", "static primary-suspension force per wheel S0; the static contact force is S0 + m g"),
    "hertz_constant": ("N/m1.5", "Hertz contact constant C_H in F = C_H max(d, 0)^(3/2)"),
    "suspension_stiffness": ("N/m", "primary suspension stiffness k per wheel"),
    "suspension_damping": ("N.s/m", "primary suspension damping c per wheel"),
    "gravity": ("m/s2", "gravitational acceleration acting on the carried unsprung masses"),
    "roughness_amplitude": ("m", "amplitude a of the rail-fixed roughness r = a sin(2 pi x / lambda) (added to the "
                                 "roughness table, if any)"),
    "roughness_wavelength": ("m", "wavelength lambda of the sine roughness"),
    "max_step": ("s", "longest communication step taken in one call: the contacts are solved at every kernel time "
                      "step, so a call's cost grows with its step; a longer step is refused at once (fmi2Error, with "
                      "the reason); from the kernel time step up to "
                      f"{LONGEST_MAX_STEP:g} s"),
}
_CONTRACT_PARAMETERS = {
    "suspension": tuple(_PARAMETERS),
    "wheel": ("mass", "static_load", "hertz_constant", "gravity", "roughness_amplitude", "roughness_wavelength",
              "max_step"),
    "hertz": ("mass", "static_load", "hertz_constant", "gravity", "roughness_amplitude", "roughness_wavelength",
              "max_step"),
}
_SIGNALS = {  # unit, description of contact i (from the wheel's static equilibrium at the start, positive down)
    "za": ("m", "vehicle's primary-suspension attachment point above wheel {i}, from its start equilibrium, positive down"),
    "vza": ("m/s", "velocity of the attachment point above wheel {i}, positive down"),
    "S": ("N", "primary-suspension force on the vehicle above wheel {i}, positive pushing the vehicle up "
               "(= the spring's force down on the wheel), at the communication point"),
    "S_mean": ("N", "mean of S[{i}] over the last communication step"),
    "S_apply": ("N", "suspension force for the vehicle to apply over the next communication step: the last step's "
                     "mean extrapolated one step, corrected so that vehicle and rail exchange the same impulse "
                     "(connect it with a master that steps all FMUs from the same exchanged values)"),
    "z": ("m", "wheel {i} vertical displacement from its static equilibrium at the start, positive down"),
    "vz": ("m/s", "wheel {i} vertical velocity, positive down"),
    "F": ("N", "contact force between wheel {i} and the rail, positive pressing the rail down"),
    "F_mean": ("N", "mean of F[{i}] over the last communication step (impulse / step)"),
    "F_apply": ("N", "contact force for the vehicle to apply to wheel {i} over the next communication step: the last "
                     "step's mean extrapolated one step, corrected so that vehicle and rail exchange the same impulse "
                     "(connect it with a master that steps all FMUs from the same exchanged values)"),
    "w": ("m", "rail vertical displacement at contact {i}, positive down"),
    "x": ("m", "position of contact {i} along the rail (sleepers at (k + 1/2) d); within a step it moves at the "
               "contact's speed (see v[{i}])"),
    "v": ("m/s", "speed of contact {i} along the rail, at which x[{i}] moves within a communication step; where "
                 "v[{i}] = 0 (its start value: a master that connects only x) x[{i}] moves at the speed of the last "
                 "step instead, (x(t) - x(t - h)) / h from the x of the last two communication points (none at the "
                 "first step; a contact whose x does not move stands)"),
    "r_wheel": ("m", "wheel-fixed roughness at contact {i}, positive a bump toward the rail (held over a step)"),
}
_WHEEL_INPUT = {"S": "suspension force of the vehicle on wheel {i}, positive pushing the wheel down (extrapolated "
                     "linearly from the last two communication points within a step)",
                "z": "vehicle's wheel {i} displacement from its static equilibrium at the start, positive down "
                     "(the wheel's start position is taken as that equilibrium)"}
ARRAYS = ("za", "vza", "S", "S_mean", "S_apply", "z", "vz", "F", "F_mean", "F_apply", "w", "x", "v", "r_wheel")  # per-contact attributes
#: FMI 3.0: each structural parameter and the arrays it sizes (the per-contact signals and wheel profile
#: parameters, the sleeper outputs)
FMI3_ARRAYS = {"n_contacts": (*ARRAYS, "wheel_profile", "wheel_phase"), "n_sleepers": SLEEPER_QUANTITIES}
#: the native model's attributes: parameters first, then signals, then the per-contact parameters of a wheel profile
ATTRIBUTES = (*PARAMETERS, "cross_coupling", *ARRAYS, "wheel_phase", "wheel_profile", "trapezoidal_vehicle",
              *SLEEPER_QUANTITIES)
#: hertz: how the vehicle integrates the F_apply it holds (railgreen.contact.VEHICLE_INTEGRATIONS, held_output)
TRAPEZOIDAL_VEHICLE = (
    "how the vehicle integrates the F_apply[i] it holds over a step. false (default): it applies the held force over "
    "the whole step (an exact zero-order hold, RK4 or any one-step method with the input held). true: it takes one "
    "step of Newmark's average acceleration (trapezoidal rule) per communication step, the acceleration at the "
    "step's start being the previous step's end (computed with the force held then) and the one at its end with "
    "the newly held force, so that it applies the mean of its last two held forces; F_apply[i] is then chosen so "
    "that this mean is the force it must apply (F_apply may then alternate about that force). A trapezoidal "
    "vehicle with n sub-steps per communication step applies the held force over all but the first half sub-step: "
    "false is the nearer setting, exact as n grows")



def contact_variables(contract: str, n_contacts: int, initial_positions: tuple[float, ...],
                      dt: float, wheel_table: Table = ((), ()), sleepers: tuple[float, ...] = ()) -> list[Variable]:
    """All variables of a RailContact FMU of a contract with n contacts on a kernel of time step dt (s: the least
    max_step); with a wheel profile (s, r; m) per contact wheel_profile[i] and wheel_phase[i]; with sleepers (m)
    their Q_pad[k], Q_ballast[k], z_sleeper[k]. Outputs have no direct feedthrough: after doStep(t, h) they are
    the values at t + h, computed from the inputs of t (extrapolated)."""
    defaults = PARAMETER_DEFAULTS
    bounds = {"max_step": {"limit": LONGEST_MAX_STEP, "minimum": dt}}  # declared min/max (the model checks them)
    out = [Variable(name, "Real", "parameter", _PARAMETERS[name][1], unit=_PARAMETERS[name][0], start=defaults[name],
                    variability="fixed", initial="exact", attribute=name, index=-1, **bounds.get(name, {}))
           for name in _CONTRACT_PARAMETERS[contract]]
    out.append(Variable("cross_coupling", "Boolean", "parameter", "include the waves each contact sends to the others",
                        start=True, variability="fixed", initial="exact", attribute="cross_coupling", index=-1))
    if contract == "hertz":
        out.append(Variable("trapezoidal_vehicle", "Boolean", "parameter", TRAPEZOIDAL_VEHICLE, start=False,
                            variability="fixed", initial="exact", attribute="trapezoidal_vehicle", index=-1))
    if wheel_table[0]:
        out += _wheel_profile_variables(n_contacts, wheel_table)
    for name in CONTRACT_INPUTS[contract]:
        start = {"x": None, "S": defaults["static_load"]}.get(name, 0.0)
        out += [Variable(f"{name}[{i + 1}]", "Real", "input", _signal_text(name, i, inputs=True),
                         unit=_SIGNALS[name][0], start=float(initial_positions[i]) if start is None else start,
                         attribute=name, index=i, limit=LIMITS[name]) for i in range(n_contacts)]
    for name in CONTRACT_OUTPUTS[contract]:
        out += [Variable(f"{name}[{i + 1}]", "Real", "output", _signal_text(name, i, inputs=False),
                         unit=_SIGNALS[name][0], initial="calculated", attribute=name, index=i)
                for i in range(n_contacts)]
    return out + sleeper_variables(sleepers, lambda quantity, k: (quantity, k))


def _wheel_profile_variables(n_contacts: int, wheel_table: Table) -> list[Variable]:
    """wheel_profile[i] and wheel_phase[i] (fixed parameters) of a wheel profile of circumference C = the last s."""
    points, circumference = len(wheel_table[0]), wheel_table[0][-1]
    profile = (f"the wheel-fixed profile r_w(s) compiled into this FMU ({points} points, circumference C = "
               f"{circumference:g} m; r_w positive a bump toward the rail, a flat negative)")
    carried = wheel_profile_defaults(n_contacts)
    out = [Variable(f"wheel_profile[{i + 1}]", "Boolean", "parameter",
                    f"wheel {i + 1} carries {profile}: its contact's roughness gains r_w at every kernel time step, at "
                    f"the distance rolled since the start (see wheel_phase[{i + 1}]); default true for the first contact only "
                    f"(a flat is on one wheel: set it for others to give them the same profile)",
                    start=bool(carried[i]), variability="fixed", initial="exact", attribute="wheel_profile", index=i)
           for i in range(n_contacts)]
    out += [Variable(f"wheel_phase[{i + 1}]", "Real", "parameter",
                     f"rolled distance s of wheel {i + 1} on its profile when contact {i + 1} is at its start position "
                     f"x_start (where the model starts): the roughness gains r_w((wheel_phase[{i + 1}] + x[{i + 1}] - "
                     f"x_start) mod C), s growing as the contact moves toward +x; 0 <= wheel_phase < C",
                     unit="m", start=0.0, variability="fixed", initial="exact", attribute="wheel_phase", index=i,
                     limit=circumference, minimum=0.0)
            for i in range(n_contacts)]
    return out


def _signal_text(name: str, i: int, inputs: bool) -> str:
    text = _WHEEL_INPUT[name] if inputs and name in _WHEEL_INPUT else _SIGNALS[name][1]
    return text.format(i=i + 1)
