"""The RailTrack FMU's variables: defined once, read by both runtimes' adapters and by the model
description generator. Value references are the positions in this list."""

from __future__ import annotations

from ....kernel import OBSERVER_QUANTITIES, SLEEPER_QUANTITIES
from ....railtrack import FLAGS, LIMITS
from ...fmi.quantities import quantity_variables, sleeper_variables
from ...fmi.variables import Variable

KERNEL_FILE = "kernel.bin"  # resources/: the kernel, read by both runtimes
CONFIG_FILE = "railtrack.json"  # resources/ of the Python runtime: its configuration (the native one compiles it in)
ATTRIBUTES = (*FLAGS, "x_obs", "F", "x", "v", "w", "coupling")  # the model fields the variables refer to
OBSERVER_SUFFIX = "_obs"  # the observer quantities' names: v_obs, a_obs, M_obs
ARRAYS = {"n_contacts": ("F", "x", "v", "w", "w_pred", "C0", "C1"),
          "n_observers": ("x_obs", "w_obs", *(q + OBSERVER_SUFFIX for q in OBSERVER_QUANTITIES)),
          "n_sleepers": SLEEPER_QUANTITIES}  # FMI 3.0
#: FMI 2.0 canInterpolateInputs: the inputs are extrapolated over a step and fmi2SetRealInputDerivatives is taken
#: (first derivatives of F, x, v); read by the model description generator (fmi/model_description.py)
CAN_INTERPOLATE_INPUTS = True
#: how the inputs move within a communication step (railgreen.railtrack), part of their descriptions
_OVER_A_STEP = ("; within a communication step (not with delayed_inputs) {what}, or it moves by its first "
                "derivative times the step if the master gave one at the step's start (FMI 2.0 "
                "fmi2SetRealInputDerivatives; for that step only): after doStep it reads its value at the step's end "
                "until the master sets it")


def railtrack_variables(n_contacts: int, observers: tuple[float, ...], initial_positions: tuple[float, ...],
                        sleepers: tuple[float, ...] = (), observer_quantities: tuple[str, ...] = ()) -> list[Variable]:
    """All variables of a RailTrack FMU with n contacts, the given observer positions (m), sleepers (m, at
    (k + 1/2) d) and the quantities the observers read besides w (of OBSERVER_QUANTITIES, in that order)."""
    out = [
        Variable("start_static", "Boolean", "parameter", "start in static equilibrium under the initial forces "
                 "at the initial positions (false: rail at rest, forces applied at t = 0)", start=True,
                 variability="fixed", initial="exact", attribute="start_static", index=-1),
        Variable("cross_coupling", "Boolean", "parameter", "include the waves each contact sends to the others "
                 "(false: each contact sees only its own force)", start=True, variability="fixed",
                 initial="exact", attribute="cross_coupling", index=-1),
        Variable("delayed_inputs", "Boolean", "parameter", "coupling mode for wheel models that solve the contact "
                 "themselves: steps are one kernel dt, F and x at a communication point are the wheel's values of "
                 "that point (solved in its previous step), and w_pred, C0, C1 describe the displacement at the end "
                 "of the coming step", start=False,
                 variability="fixed", initial="exact", attribute="delayed_inputs", index=-1),
    ]
    out += [Variable(f"x_obs[{k + 1}]", "Real", "parameter", f"position of fixed observer {k + 1} along the rail",
                     unit="m", start=float(x), variability="fixed", initial="exact", attribute="x_obs", index=k,
                     limit=LIMITS["x_obs"])
            for k, x in enumerate(observers)]
    out += [Variable(f"F[{i + 1}]", "Real", "input", f"contact force of wheel {i + 1} on the rail, positive "
                     "pressing the rail down" + _OVER_A_STEP.format(what="it is held"), unit="N", start=0.0,
                     attribute="F", index=i, limit=LIMITS["F"])
            for i in range(n_contacts)]
    out += [Variable(f"x[{i + 1}]", "Real", "input", f"position of contact {i + 1} along the rail (origin midway "
                     "between two sleepers, sleepers at (k + 1/2) d)"
                     + _OVER_A_STEP.format(what=f"it moves at the contact's speed (see v[{i + 1}])"),
                     unit="m", start=float(initial_positions[i]), attribute="x", index=i, limit=LIMITS["x"])
            for i in range(n_contacts)]
    out += [Variable(f"v[{i + 1}]", "Real", "input", f"speed of contact {i + 1} along the rail, at which x[{i + 1}] "
                     f"moves within a communication step; where v[{i + 1}] = 0 (its start value: a master that "
                     f"connects only F and x) x[{i + 1}] moves at the speed of the last step instead, (x(t) - "
                     "x(t - h)) / h from the x of the last two communication points (none at the first step; a load "
                     "whose x does not move stands); with delayed_inputs it places the next contact solve and the "
                     "start (the forces have moved at this speed up to the initial positions)"
                     + _OVER_A_STEP.format(what="v itself is held"), unit="m/s",
                     start=0.0, attribute="v", index=i, limit=LIMITS["v"]) for i in range(n_contacts)]
    out += [Variable(f"w[{i + 1}]", "Real", "output", f"rail vertical displacement at contact {i + 1}, positive down",
                     unit="m", initial="calculated", attribute="w", index=i, depends=("F", "x")) for i in range(n_contacts)]
    out += [Variable(f"w_pred[{i + 1}]", "Real", "output", f"coupling: displacement at contact {i + 1} at the next "
                     "contact-solve time from all forces but the contact's own last two samples; "
                     "w = w_pred + C1 F_last + C0 F_new", unit="m", initial="calculated", attribute="coupling", index=3 * i,
                     depends=("x",))
            for i in range(n_contacts)]
    out += [Variable(f"C0[{i + 1}]", "Real", "output", f"coupling: compliance of contact {i + 1} to its new force "
                     "(kernel weight at lag 0)", unit="m/N", initial="calculated", attribute="coupling", index=3 * i + 1,
                     depends=("x",))
            for i in range(n_contacts)]
    out += [Variable(f"C1[{i + 1}]", "Real", "output", f"coupling: compliance of contact {i + 1} to its last force "
                     "(kernel weight at lag 1)", unit="m/N", initial="calculated", attribute="coupling", index=3 * i + 2,
                     depends=("x",))
            for i in range(n_contacts)]
    out += [Variable(f"w_obs[{k + 1}]", "Real", "output", f"rail vertical displacement at observer {k + 1}, "
                     "positive down", unit="m", initial="calculated", attribute="w", index=n_contacts + k, depends=("F", "x"))
            for k in range(len(observers))]
    first = n_contacts + len(observers)  # RailTrackModel.outputs: the sleeper quantities after the observers
    out += sleeper_variables(sleepers, lambda quantity, k: ("w", first + SLEEPER_QUANTITIES.index(quantity)
                                                             * len(sleepers) + k), depends=("F", "x"))
    first += len(SLEEPER_QUANTITIES) * len(sleepers)  # then the observer quantities
    return out + quantity_variables(observer_quantities, observers, "observer",
                                    lambda quantity, k: ("w", first + observer_quantities.index(quantity)
                                                         * len(observers) + k),
                                    depends=("F", "x"), suffix=OBSERVER_SUFFIX, fixed=False)
