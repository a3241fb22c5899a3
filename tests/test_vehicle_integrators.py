"""The hertz contract across vehicle integrators (issue 23, point 4): the example HalfBogieWithWheels holding
F_apply over each step and integrating by an exact zero-order hold or by Newmark's trapezoidal rule (one step per
communication step), on a native RailContact FMU in the Jacobi fmpy master of examples/vehicle_coupling.py, over
the 0.6 mm dip at 60 m/s (the leading wheel loses contact for about 0.5 ms), against the monolithic solution of the
same equations and kernel. The error is the largest contact-force difference, of the dynamic force amplitude."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_runner import run
from test_vehicle_coupling import DURATION, SETTINGS, SPEED, dip_table, kernel, monolithic  # noqa: F401 (fixtures)

from railgreen.build import build_contact_fmu
from railgreen.contact import ContactParameters
from railgreen.vehicles import build_vehicle_fmus

REQUIREMENT = 0.02  # of the dynamic force: issue 23, point 4


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("vehicle_integrators")
    dip = folder / "dip.csv"
    np.savetxt(dip, dip_table(), delimiter=",", header="x,r", comments="")
    rail = build_contact_fmu(contract="hertz", contacts=2, out=folder / "rail_hertz.fmu", settings=SETTINGS,
                             roughness=dip, progress=False, runtime="native")["fmu"]
    return {"rail": rail, "vehicle": str(build_vehicle_fmus(folder)["HalfBogieWithWheels"]), "dip": dip}


def _error(setup: dict, monolithic: dict, dt: float, integration: str, trapezoidal_vehicle: bool) -> float:
    """The co-simulation at h = dt against the monolithic force at the same times, of the dynamic force."""
    steps = int(round(DURATION / dt))
    result = run("vehicle_cosim", module="contact_runner", skip_teardown=True, rail=setup["rail"],
                 vehicle=setup["vehicle"], contract="hertz", h=dt, steps=steps,
                 vehicle_start={"speed": SPEED, "integration": integration},
                 rail_start={"trapezoidal_vehicle": trapezoidal_vehicle})
    force = np.array(result["F"])
    assert force.min() == 0.0 and force[-1].min() > 0  # the contact is lost and regained
    dynamic = np.max(np.abs(monolithic["F"] - ContactParameters().static_force))
    error = float(np.max(np.abs(force - monolithic["F"][1:][:steps])) / dynamic)
    print(f"{integration}, trapezoidal_vehicle = {trapezoidal_vehicle}: {error:.2e} of the dynamic force")
    return error


def test_hertz_contract_holds_for_a_zero_order_hold_and_a_trapezoidal_vehicle(kernel, setup: dict,
                                                                              monolithic: dict) -> None:
    """Both within the requirement with the parameter set as the vehicle integrates. Error model of the old setting
    (trapezoidal_vehicle = false for the trapezoidal vehicle): its impulse over a step is h (F_before + F_held) / 2,
    the force half a step late, an error of about h/2 |dF/dt| at the steepest force change; the test asks for at
    least a quarter of that estimate (the loop's feedback reduces it), and for the fixed runs at most a tenth of it
    (what remains is the coupling's own error, the same for both integrators: 3e-5 measured)."""
    dt = kernel.dt
    lag = 0.5 * np.max(np.abs(np.diff(monolithic["F"], axis=0))) / np.max(np.abs(monolithic["F"] - ContactParameters().static_force))
    hold = _error(setup, monolithic, dt, "zoh", False)
    trapezoidal = _error(setup, monolithic, dt, "trapezoidal", True)
    old = _error(setup, monolithic, dt, "trapezoidal", False)
    print(f"half-step lag estimate {lag:.2e}")
    assert hold < min(REQUIREMENT, 0.1 * lag) and trapezoidal < min(REQUIREMENT, 0.1 * lag)
    assert old > 0.25 * lag
