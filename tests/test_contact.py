"""The contact-carrying rail (railgreen.contact): roughness input, the contracts' equations against an
independent wheel-rail solution, the static start, and the RailContact FMU's rules."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmu_runner import run
from test_native import SANITIZER_ENV, _compile_with_sanitizers
from test_sleepers import defective_track_file, sleepers_at

from railgreen.build import RUNTIMES, build_contact_fmu
from railgreen.contact import (CONTRACTS, ContactParameters, ContactRail, Roughness, RoughnessFileError, read_roughness,
                               train_positions)
from railgreen.contact_model import LONGEST_MAX_STEP, MAX_STEP, ContactRailModel
from railgreen.coupled import simulate_monolithic
from railgreen.fmus.fmi.native import fmi_headers
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.wheel import WheelParameters

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = KernelSettings()
COARSE = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ)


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


def run_contact_driver(fmu: str, folder: Path, steps: int = 40, sanitize: bool = True) -> subprocess.CompletedProcess:
    """tests/contact_driver.c compiled with the native FMU's sources/ (in folder) under ASan + UBSan, run for steps
    steps of 1 ms; sanitize=False: the runtime's own optimised build, timed (the driver's --time)."""
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder / "fmu")
    sources, driver = folder / "fmu" / "sources", folder / "driver"
    _compile_with_sanitizers([ROOT / "tests" / "contact_driver.c", *sorted(sources.glob("*.c"))], [fmi_headers(), sources],
                             driver, sanitize=sanitize)
    result = subprocess.run([str(driver), str(folder / "fmu" / "resources"), str(steps), *(() if sanitize else ("--time",))],
                            capture_output=True, text=True, env={**os.environ, **SANITIZER_ENV}, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def sanitized_fmus(fmus: dict, track, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """contract -> the native FMU the sanitizers run: fmus' for suspension and hertz; for wheel one with sleeper
    outputs (k = 0..3) on a track with a half-ballast and a hanging sleeper (tests/test_sleepers.py; coarse kernels),
    so that the sleeper streams, the defects' chains and their states run too (a case of its own would cost another
    compilation with the sanitizers, some 25 s)."""
    folder = tmp_path_factory.mktemp("sanitized")
    built = build_contact_fmu(contract="wheel", track_file=defective_track_file(folder), contacts=2,
                              sleepers=sleepers_at(track, 0, 3), out=folder / "RailContact.fmu", settings=COARSE,
                              cache_dir=ROOT / ".cache" / "kernels", progress=False, runtime="native")
    return {**{c: fmus[c, "native"] for c in CONTRACTS}, "wheel": built["fmu"]}


@pytest.mark.parametrize("contract", CONTRACTS)
def test_native_sources_run_clean_under_address_and_ub_sanitizers(sanitized_fmus: dict, contract: str,
                                                                  tmp_path: Path) -> None:
    """tests/contact_driver.c + the FMU's sources/ under ASan + UBSan: 40 steps of 1 ms with states, reset and
    refusals; no sanitizer report, every call returns what it should, every output finite, the refusals logged (the
    runtimes' agreement is checked in tests/test_vehicle_coupling.py, tests/test_sleepers.py and by the state swap
    above)."""
    result = run_contact_driver(sanitized_fmus[contract], tmp_path)
    assert "Sanitizer" not in result.stderr and "runtime error" not in result.stderr, result.stderr[-3000:]
    assert result.stdout.strip().endswith("OK: 0 failure(s)")
    assert "x[1] = nan is not finite" in result.stdout and "invalid parameters: mass" in result.stdout
    assert np.all([np.isfinite(float(line.split()[2])) for line in result.stdout.splitlines() if line.startswith("F ")])


# ---- inputs a master may leave out, conventions that cannot be missed, steps that cannot block ------------------
def test_a_contact_without_v_moves_at_the_speed_of_its_last_step(kernel) -> None:
    """Only x connected (v left at 0): from the second step on the contact moves at (x(t) - x(t - h)) / h, the
    speed a master connecting v would send: the forces equal such a master's (v = 0 at the first step, the true
    speed after) to rounding. A contact whose x does not move stands."""
    h, speed, steps = 1e-3, 40.0, 12
    positions = (0.0, -2.5)
    runs = {}
    for case in ("x only", "v from the second point"):
        model = ContactRailModel(kernel, "suspension", 2, positions)
        model.exit_initialization()
        forces = []
        for k in range(steps):
            for i in range(2):
                model.set_real("x", i, positions[i] + speed * k * h)
                if case != "x only" and k > 0:
                    model.set_real("v", i, speed)
            model.step(k * h, h)
            forces.append(model.get_real("F", 0))
        runs[case] = np.array(forces)
    dynamic = np.max(np.abs(runs["x only"] - runs["x only"][0]))
    assert dynamic > 1.0  # the sleepers passed: the force moved by > 1 N
    np.testing.assert_allclose(runs["x only"], runs["v from the second point"], rtol=1e-12)
    standing = ContactRailModel(kernel, "suspension", 2, positions)
    standing.exit_initialization()
    standing.step(0.0, h)
    standing.step(h, h)
    np.testing.assert_allclose(standing.get_real("F", 0), ContactParameters().static_force, rtol=1e-9)


START_CONTRADICTIONS = {  # contract -> (start values, the warning's text for contact 1, values without a warning)
    "wheel": ({"S[1]": 50000.0, "S[2]": 50000.0},
              "start values contradict the parameters: S[1] = 5e+04 N at the start differs from static_load = 6e+04 "
              "N by 16.7 per cent; the FMU starts in static equilibrium under the S[1] sent (contact force S[1] + m g "
              "= 55886 N; the wheel contract does not use static_load) (and at 1 more contact(s))",
              {"S[1]": 60300.0}),
    "suspension": ({"za[1]": 0.02},
                   "start values contradict the parameters: za[1] = 0.02 m at the start is not the equilibrium datum "
                   "0 (displacements are from the static equilibrium of the start): the suspension force S0 + k za "
                   "would be 84000 N, 40 per cent off static_load = 6e+04 N; the FMU takes the start as the "
                   "equilibrium (z[1] starts at za[1], S[1] at static_load)", {"za[1]": 4e-4}),
    "hertz": ({"z[2]": -1e-5},
              "start values contradict the parameters: z[2] = -1e-05 m at the start is not the equilibrium datum 0 "
              "(displacements are from the static equilibrium of the start): a wheel there would press the rail "
              "with 53766.7 N, 18.4 per cent off the static contact force static_load + m g = 65886 N; the FMU "
              "takes the start as the equilibrium (F[2] starts at 65886 N)", {"z[1]": 3e-7}),
}


@pytest.mark.parametrize("contract", CONTRACTS)
def test_start_values_that_contradict_the_parameters_are_warned_of(fmus: dict, contract: str) -> None:
    """A vehicle's start values beyond 1 % of what the parameters imply (wheel: S against static_load; suspension:
    k za against static_load, the datum being 0; hertz: the Hertz force at z against static_load + m g): a warning
    naming both numbers and what the FMU does, in both runtimes alike, from exitInitializationMode (values set in
    initialization) or from the first step (values set after it); within 1 % (rounding, a slightly different
    load): none. The warned start is the documented one: the run goes on (fmi2Warning, then fmi2OK)."""
    contradicting, text, within = START_CONTRADICTIONS[contract]
    logs = {}
    for runtime in RUNTIMES:
        result = run("start_warnings", module="contact_runner", fmu=fmus[contract, runtime], h=1e-3, contacts=2,
                     start=contradicting, late=contradicting)
        assert result["statuses"] == {"exit": 1, "early step": 0, "late exit": 0, "late first step": 1,
                                      "late next step": 0}, runtime
        logs[runtime] = [line for line in result["_log"] if "contradict" in line]
        assert logs[runtime] == [f"[WARNING] {text}"] * 2, runtime  # exitInitializationMode, the late first step
        quiet = run("start_warnings", module="contact_runner", fmu=fmus[contract, runtime], h=1e-3, contacts=2,
                    start=within, late=within)
        assert set(quiet["statuses"].values()) == {0} and not any("contradict" in line for line in quiet["_log"])
    assert logs["python"] == logs["native"]


@pytest.mark.parametrize("runtime", RUNTIMES)
def test_a_step_longer_than_max_step_is_refused_at_once(fmus: dict, runtime: str) -> None:
    """doStep(0, 45 129 s) used to walk 1.8e9 kernel samples for hours: now fmi2Error at once, with the step, the
    limit and how to raise it; a step of max_step is taken; max_step is declared (s, min the kernel dt, max
    LONGEST_MAX_STEP) and values outside that range are refused when initialization ends."""
    fmu = fmus["hertz", runtime]
    result = run("long_steps", module="contact_runner", fmu=fmu, dt=SETTINGS.dt, contacts=2)
    assert result["huge"] == 3 and result["huge_seconds"] < 1.0
    assert {k: result[k] for k in ("at the limit", "beyond the limit", "then within", "below dt", "beyond 3600 s")} \
        == {"at the limit": 0, "beyond the limit": 3, "then within": 0, "below dt": 3, "beyond 3600 s": 3}
    log = "\n".join(result["_log"])
    assert ("communication step 45129 s refused: it is longer than max_step = 2 s, the longest step this FMU takes "
            "in one call (it solves the contacts at every kernel time step, 2.5e-05 s); set the parameter max_step "
            "(up to 3.6e+03 s) before initialization ends to take longer steps") in log
    assert "communication step 0.000125 s refused: it is longer than max_step = 0.0001 s" in log
    assert "invalid parameters: max_step must be between the kernel time step 2.5e-05 s and 3.6e+03 s, got 1.25e-05" in log
    assert "got 1e+04" in log
    with zipfile.ZipFile(fmu) as archive:
        md = ElementTree.fromstring(archive.read("modelDescription.xml"))
    (variable,) = [v for v in md.iter("ScalarVariable") if v.get("name") == "max_step"]
    assert (variable.get("causality"), variable.get("variability")) == ("parameter", "fixed")
    real = variable.find("Real").attrib
    assert (real["unit"], float(real["min"]), float(real["max"]), float(real["start"])) == \
        ("s", SETTINGS.dt, LONGEST_MAX_STEP, MAX_STEP)


@pytest.mark.parametrize("runtime", RUNTIMES)
def test_a_train_of_bogies_beyond_the_range_is_its_bogies_apart(tmp_path: Path, runtime: str) -> None:
    """16 contacts of four 40 m cars (bogies 15 m and 20 m apart: beyond the kernel's reach, max(6 m, (B + 2) d) =
    8.4 m, of each other, and of the positions each bogie has had over the memory) give each bogie's outputs as a
    2-contact FMU alone: the pairs between bogies are skipped and would add 0. Over 30 steps of 1 ms the two agree to
    1e-12 of each output's largest value (measured: 4e-15 in both runtimes): the train's forces come from one
    Gauss-Seidel over all its contacts, stopped at 1e-13 of the force at each sample, a bogie's from its own, and the
    sums over the sources run in other orders; the rail and the wheels carry such differences on without growth."""
    positions = train_positions(car_length=40.0)
    fmus = {}
    for name, contacts in (("train", positions), ("bogie", positions[:2])):
        built = build_contact_fmu(contract="suspension", contacts=len(contacts), initial_positions=contacts,
                                  out=tmp_path / f"{name}.fmu", settings=COARSE, progress=False, runtime=runtime)
        assert not built["problems"], built["problems"]
        fmus[name] = built["fmu"]
    outputs = ["F", "w", "z", "S_apply"]
    result = run("bogies_apart", module="contact_runner", h=1e-3, steps=30, positions=list(positions), outputs=outputs,
                 **fmus)
    train, bogies = np.array(result["train"]), np.array(result["bogies"])  # (step, output, contact)
    scale = np.max(np.abs(bogies), axis=(0, 2))
    difference = np.max(np.abs(train - bogies), axis=(0, 2)) / scale
    assert np.all(difference <= 1e-12), dict(zip(outputs, difference))
    assert np.ptp(bogies[:, 0]) > 1e3  # the forces do vary (N): roughness and bounce reach the contacts
