"""The contact-carrying rail (railgreen.contact): roughness input, the contracts' equations against an
independent wheel-rail solution, the static start, and the RailContact FMU's rules."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_runner import run
from test_native import SANITIZER_ENV, _compile_with_sanitizers

from railgreen.build import RUNTIMES, build_contact_fmu
from railgreen.contact import CONTRACTS, ContactParameters, ContactRail, Roughness, RoughnessFileError, read_roughness
from railgreen.coupled import simulate_monolithic
from railgreen.fmus.fmi.native import fmi_headers
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.wheel import WheelParameters

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = KernelSettings()


@pytest.fixture(scope="module")
def kernel(track):
    return cached_kernel(track, SETTINGS, ROOT / ".cache" / "kernels", progress=False)[0]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], str]:
    """(contract, runtime) -> RailContact FMU with two contacts."""
    folder = tmp_path_factory.mktemp("contact")
    built = {(c, r): build_contact_fmu(contract=c, contacts=2, out=folder / f"{c}_{r}.fmu", settings=SETTINGS,
                                       progress=False, runtime=r) for c in CONTRACTS for r in RUNTIMES}
    assert all(not b["problems"] for b in built.values()), {k: b["problems"] for k, b in built.items()}
    return {k: b["fmu"] for k, b in built.items()}


@pytest.mark.parametrize("text, message", [("a,b\n0,0\n1,0\n", "header"), ("x,r\n0,0\n", "at least two"),
                                           ("x,r\n0,0\n0,1\n", "increase"), ("x,r\n0,0\n1,nan\n", "finite"),
                                           ("x,r\n0,0\n1\n", "two numbers")])
def test_bad_roughness_files_are_refused_with_the_reason(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "r.csv"
    path.write_text(text)
    with pytest.raises(RoughnessFileError, match=message):
        read_roughness(path)
    with pytest.raises(RoughnessFileError, match="cannot be read"):
        read_roughness(tmp_path / "missing.csv")


def test_roughness_table_interpolates_linearly_and_is_zero_outside(tmp_path: Path) -> None:
    path = tmp_path / "dip.csv"
    path.write_text("x,r\n1.0,0.0\n1.2,-6e-4\n1.4,0.0\n")
    table = Roughness(*read_roughness(path), amplitude=1e-5, wavelength=0.1)
    x = np.array([0.5, 1.1, 1.3, 2.0])
    sine = 1e-5 * np.sin(2 * np.pi * x / 0.1)
    np.testing.assert_allclose(table(x) - sine, [0.0, -3e-4, -3e-4, 0.0], atol=1e-15)
    slope = table.slope(x) - 1e-5 * 2 * np.pi / 0.1 * np.cos(2 * np.pi * x / 0.1)
    np.testing.assert_allclose(slope, [0.0, -3e-3, 3e-3, 0.0], atol=1e-12)


def test_wheel_contract_is_the_reference_wheel_on_the_rail(kernel) -> None:
    """With S held at P0 and no gravity the wheel contract solves the reference Wheel's equations
    (railgreen.wheel, M z'' = P0 - F, solved by simulate_monolithic: another code path). The two starts differ
    slightly (the reference places the wheel on the rail's w one sample ahead), a free vibration of 8e-4 of
    the dynamic force that decays; after 5 ms the two agree to 7.7e-5 (measured), asserted < 2e-4."""
    v, wavelength, amplitude, n = 40.0, 40.0 / 772.0, 2e-6, 400
    wheel = WheelParameters(speed=v, roughness_amplitude=amplitude, roughness_wavelength=wavelength)
    reference = simulate_monolithic(kernel, [wheel], n * kernel.dt)["F"][:n, 0]
    rail = ContactRail(kernel, "wheel", 1, ContactParameters(gravity=0.0), Roughness(amplitude=amplitude,
                                                                                         wavelength=wavelength))
    inputs = {"S": np.array([wheel.static_load]), "x": np.array([-v * kernel.dt]), "v": np.array([v]),
              "r_wheel": np.zeros(1)}
    rail.start(inputs)  # the reference's first sample (t = 0) is ours at dt: start one sample earlier
    force = []
    for k in range(n):
        inputs["x"] = np.array([v * (k - 1) * kernel.dt])
        rail.step(inputs, 1)
        force.append(rail.outputs()["F"][0])
    error = np.abs(np.array(force) - reference) / np.max(np.abs(reference - wheel.static_load))
    assert error.max() < 2e-3 and error[200:].max() < 2e-4, (error.max(), error[200:].max())


@pytest.mark.parametrize("contract", CONTRACTS)
def test_a_standing_vehicle_stays_in_static_equilibrium(kernel, contract: str) -> None:
    """No motion, no roughness: F stays S0 + m g, S stays S0, the wheel stays at z = 0 (one 2.5 ms step)."""
    p = ContactParameters()
    rail = ContactRail(kernel, contract, 2, p)
    inputs = {"x": np.array([0.3, -2.2]), "v": np.zeros(2), "r_wheel": np.zeros(2), "S": np.full(2, p.static_load),
              "za": np.zeros(2), "vza": np.zeros(2), "z": np.zeros(2), "vz": np.zeros(2)}
    rail.start(inputs)
    rail.step(inputs, 100)
    out = rail.outputs()
    np.testing.assert_allclose(out["F"], p.static_force, rtol=1e-9)
    for name in ("z", "vz"):
        if name in out:
            np.testing.assert_allclose(out[name], 0.0, atol=1e-12)
    if "S" in out:
        np.testing.assert_allclose(out["S_mean"], p.static_load, rtol=1e-9)


@pytest.mark.parametrize("contract, runtime", [(c, "native") for c in CONTRACTS] + [("wheel", "python")])
def test_contact_fmu_rules(fmus: dict, contract: str, runtime: str) -> None:
    """Outputs in initialization are the static start; a NaN input is a warning (value kept) and refuses the next
    step; fixed parameters after initialization and fractional steps are errors; a state restores exactly. (The
    Python runtime's rules are one code path for the three contracts; its states of all three are in the swap
    test below.)"""
    outputs = ["F[1]", "F[2]", "w[1]"]
    result = run("rules", module="contact_runner", fmu=fmus[contract, runtime], h=1e-3, contacts=2, outputs=outputs)
    p = ContactParameters()
    np.testing.assert_allclose(result["start"][:2], p.static_force, rtol=1e-12)
    assert 2e-4 < result["start"][2] < 1e-3  # the rail's static deflection under 66 kN
    assert result["status"] == {"nan_input": "ok", "step_after_nan": "FMICallException",
                                "parameter_after_init": "FMICallException", "fraction_of_dt": "FMICallException"}
    assert result["first"] == result["again"] and result["state_bytes"] > 0


@pytest.mark.parametrize("runtime", RUNTIMES)
def test_contact_fmu_starts_from_values_set_after_initialization(fmus: dict, runtime: str) -> None:
    """libcosim and Ecos pass connected values only before the first step: the start uses them then."""
    inputs = {"S[1]": 50000.0, "S[2]": 70000.0}
    result = run("late_inputs", module="contact_runner", fmu=fmus["wheel", runtime], h=1e-3, contacts=2,
                 inputs=inputs, outputs=["F[1]", "F[2]", "z[1]"])
    assert result["late"] == result["early"]
    assert abs(result["late"][0] - result["late"][1]) > 1e4  # the start really is under those loads


@pytest.mark.parametrize("contract", CONTRACTS)
def test_the_two_runtimes_share_one_state_layout(fmus: dict, contract: str) -> None:
    """A state saved by either runtime restores in the other, and both then continue alike (outputs to 1e-12 of
    the peak: the runtimes' own agreement, tests/test_vehicle_coupling.py)."""
    outputs = ["F[1]", "F[2]", "w[1]", "w[2]"]
    result = run("swapped_states", module="contact_runner", python=fmus[contract, "python"],
                 native=fmus[contract, "native"], h=2.5e-4, contacts=2, outputs=outputs)
    for name in ("python_from_native", "native_from_python"):
        np.testing.assert_allclose(result[name], result["reference"], rtol=1e-12)


@pytest.mark.parametrize("contract", CONTRACTS)
def test_wheel_roughness_is_a_bump_toward_the_rail(kernel, contract: str) -> None:
    """r_wheel > 0 compresses the contact: over one sample the force rises by r over the compliances in series,
    the contact's linearised 1 / (1.5 C_H d0^0.5) and the rail's at lag 0 (C0; the wheel's dt^2 / 4m is 1e-4 of
    it): to 1 % (the Hertz law's curvature over r = 1e-7 m is 0.1 %). The other contact feels it only through the
    rail's lag-0 cross weight."""
    p, r = ContactParameters(), 1e-7
    inputs = {"x": np.array([0.3, -2.2]), "v": np.zeros(2), "r_wheel": np.zeros(2), "S": np.full(2, p.static_load),
              "za": np.zeros(2), "vza": np.zeros(2), "z": np.zeros(2), "vz": np.zeros(2)}
    forces = []
    for bump in (0.0, r):
        rail = ContactRail(kernel, contract, 2, p)
        rail.start(inputs)
        c0 = rail.stream.compliance_matrices(inputs["v"])[0]
        rail.step({**inputs, "r_wheel": np.array([bump, 0.0])}, 1)
        forces.append(rail.outputs()["F"])
    contact = 1 / (1.5 * p.hertz_constant * (p.static_force / p.hertz_constant) ** (1 / 3))
    rise = forces[1] - forces[0]
    assert rise[0] == pytest.approx(r / (contact + c0[0, 0]), rel=1e-2)
    # the other contact, through the kernel's lag-0 weight 2.5 m away (1 % of the own one: the band limit's spread)
    assert rise[1] == pytest.approx(-c0[1, 0] * rise[0] / (contact + c0[1, 1]), rel=5e-2)


@pytest.mark.parametrize("contract", CONTRACTS)
def test_native_sources_run_clean_under_address_and_ub_sanitizers(fmus: dict, contract: str, tmp_path: Path) -> None:
    """tests/contact_driver.c + the FMU's sources/ under ASan + UBSan: 40 steps of 1 ms (each 40 sub-steps) with
    states, reset and refusals; no sanitizer report, every call returns what it should, the forces finite (the
    runtimes' agreement is checked in tests/test_vehicle_coupling.py and by the state swap above)."""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(fmus[contract, "native"]) as fmu:
        fmu.extractall(folder)
    driver = tmp_path / "driver"
    _compile_with_sanitizers([ROOT / "tests" / "contact_driver.c", *sorted((folder / "sources").glob("*.c"))],
                             [fmi_headers(), folder / "sources"], driver)
    result = subprocess.run([str(driver), str(folder / "resources"), "40"], capture_output=True, text=True,
                            env={**os.environ, **SANITIZER_ENV}, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Sanitizer" not in result.stderr and "runtime error" not in result.stderr, result.stderr[-3000:]
    assert result.stdout.strip().endswith("OK: 0 failure(s)")
    assert "x[1] = nan is not finite" in result.stdout and "invalid parameters: mass" in result.stdout
    assert np.all([np.isfinite(float(line.split()[2])) for line in result.stdout.splitlines() if line.startswith("F ")])
