"""Wheel-rail coupling: the contact step, the Wheel FMU, and co-simulation against the monolithic solution."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from fmu_runner import run

from railgreen import TrackParameters
from railgreen import coupled
from railgreen.build import build_coupled_system
from railgreen.coupled import simulate_monolithic
from railgreen.wheel import WheelParameters, implicit_step, static_state
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel

ROOT = Path(__file__).resolve().parents[1]

SETTINGS = KernelSettings()  # the paper's 25 us: what fixed-step masters use here
STEPS = 400  # 10 ms of co-simulation per master: enough to see any drift, cheap in Python
# Timing (FMI): the outputs a master reads after doStep(t, h) are the values at t + h. The Wheel starts in static
# equilibrium at t = 0 (its start values), doStep(t, h) solves its contact at t + h, at x0 + v (t + h); the rail
# (delayed_inputs) takes that force and position at the next communication point. The reference is the monolithic
# solution with each sample at its own time t (the wheel at x0 + v t), from the same start (simulate_monolithic
# starts one kernel step before the first time point it is given: at t = 0).
# Error model of "co-simulation = monolithic solution": both solve the same equations on the same time points
# (the master's own t_k + h), so they differ only by the rail runtime's rounding. Its open-loop outputs differ from
# the numpy stream's by at most CROSS_RUNTIME_BOUND of their peak (asserted in test_native.py; measured ~1e-14);
# the closed loop turns a rail error into a force error with a gain measured below (perturbing the rail's
# predicted w by that bound with random signs every step: ~15 here); SAFETY covers sign patterns worse than random.
CROSS_RUNTIME_BOUND = 1e-12
SAFETY = 10.0


def test_contact_step_static_and_loss_of_contact() -> None:
    wheel = WheelParameters()
    state = static_state(wheel, 3e-4, 0.0)
    same = implicit_step(wheel, state, 2.5e-5, 3e-4 - 1e-10 * wheel.static_load, 1e-10, 0.0)
    assert same.force == pytest.approx(wheel.static_load, rel=1e-12)
    lifted = implicit_step(wheel, state, 2.5e-5, 3e-4 + 1e-3, 1e-10, 0.0)  # rail drops away by 1 mm
    assert lifted.force == 0.0 and np.isfinite(lifted.z)
    with pytest.raises(ValueError, match="mass"):
        WheelParameters(mass=-1.0)


@pytest.fixture(scope="module")
def kernel(track: TrackParameters):
    return cached_kernel(track, SETTINGS, ROOT / ".cache" / "kernels")[0]


@pytest.fixture(scope="module")
def one_wheel(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("system") / "one_wheel.ssp"
    return build_coupled_system(system="one_wheel", out=out, settings=SETTINGS, progress=False)


def _wheel_start(amplitude: float, frequency: float) -> dict:
    return {"roughness_amplitude": amplitude, "roughness_wavelength": 40.0 / frequency}


_REFERENCES: dict[tuple, tuple[dict, dict]] = {}  # (wheel, time points) -> (monolithic solution, gains)


def _monolithic_reference(kernel, wheel: WheelParameters, times: list[float],
                          relative: float = CROSS_RUNTIME_BOUND) -> tuple[dict, dict[str, float]]:
    """The monolithic solution (t, F, z) at the solve times `times` (s; the master's t_k + h, one per step),
    started in static equilibrium at t = 0, and the error model's gain per quantity: max |q_perturbed - q| /
    max |q| / relative, where the rail's predicted w is off by +-relative |w| (random signs) at every step, i.e.
    how much a rail rounding error of that size moves F and z. Computed once per wheel and time points (masters
    of one kind share them)."""
    key = (wheel, tuple(times))
    if key not in _REFERENCES:
        signs = np.random.default_rng(1)

        class PerturbedRail(coupled.RailStream):
            def predicted(self, known_lag: int = 0, velocity: np.ndarray | None = None) -> np.ndarray:
                w = super().predicted(known_lag, velocity)
                return w + relative * np.abs(w) * signs.choice([-1.0, 1.0], size=w.shape)

        duration = len(times) * SETTINGS.dt
        exact = simulate_monolithic(kernel, [wheel], duration, times=np.asarray(times))
        with mock.patch.object(coupled, "RailStream", PerturbedRail):
            perturbed = simulate_monolithic(kernel, [wheel], duration, times=np.asarray(times))
        gains = {q: float(np.max(np.abs(perturbed[q] - exact[q])) / np.max(np.abs(exact[q])) / relative)
                 for q in ("F", "z")}
        _REFERENCES[key] = {q: exact[q][:, 0] if q != "t" else exact[q] for q in ("t", "F", "z")}, gains
    return _REFERENCES[key]


def _assert_monolithic(kernel, wheel: WheelParameters, force: np.ndarray, times: list[float], label: str) -> None:
    """force (one per step, read after it) equals the monolithic solution at the solve times (the master's
    t_k + h), within the error model (whose gain is checked to be modest: no amplification the model would hide)."""
    monolithic, gains = _monolithic_reference(kernel, wheel, times)
    assert 1.0 < gains["F"] < 100.0, gains
    limit = SAFETY * gains["F"] * CROSS_RUNTIME_BOUND
    error = np.max(np.abs(force - monolithic["F"])) / np.max(np.abs(monolithic["F"]))
    assert error < limit, f"{label}: {error:.2e} of the peak force, error model allows {limit:.2e}"


def _solve_times(master: str, result: dict, h: float) -> list[float]:
    """The time each recorded output belongs to, t_k + h, as the Wheel computes it from the master's doStep
    arguments: fmpy (the example's loop) passes k h and h (it returns them as t); libcosim counts whole
    nanoseconds and passes t_k = n_k / 1e9 and the difference of the converted end and start (so t_k + h is
    n_{k+1} / 1e9); Ecos passes the sum of its steps and h."""
    if master == "fmpy":
        return list(result["t"])
    if master == "libcosim":
        ns = np.rint(np.asarray(result["times"]) * 1e9).astype(np.int64) + int(round(h * 1e9))
        return (ns / 1e9).tolist()
    return (np.asarray(result["times"]) + h).tolist()


@pytest.mark.parametrize("runtime", ["python", "native"])
@pytest.mark.parametrize("frequency", [100.0, 772.0])
def test_cosimulation_reproduces_the_monolithic_solution(kernel, one_wheel: dict, frequency: float,
                                                         runtime: str) -> None:
    """fmpy (own master), libcosim and Ecos from the SSP: the monolithic contact force, step for step,
    with the RailTrack FMU's Python or native runtime."""
    assert one_wheel["problems"] == []
    h, amplitude = SETTINGS.dt, 1e-5
    wheel = WheelParameters(**_wheel_start(amplitude, frequency))
    ssp = str(Path(one_wheel["ssp"]).with_name(f"one_wheel_{int(frequency)}_{runtime}.ssp"))
    build_coupled_system(system="one_wheel", out=Path(ssp), wheel=wheel, settings=SETTINGS, progress=False,
                         runtime=runtime)
    fmus = {"rail": str(Path(ssp).with_name(Path(ssp).stem + "_RailTrack.fmu")),
            "wheel": str(Path(ssp).with_name(Path(ssp).stem + "_Wheel.fmu"))}
    outputs = [["wheel1", "F"], ["wheel1", "x"]]
    fmpy = run("fmpy_system", rail=fmus["rail"], wheels=[fmus["wheel"]], h=h, steps=STEPS,
               wheel_start=[_wheel_start(amplitude, frequency)])
    runs = {
        "fmpy": {"outputs": [fmpy["F"][0], fmpy["x"][0]], "t": fmpy["t"]},
        "libcosim": run("libcosim_system", ssp=ssp, h=h, steps=STEPS, outputs=outputs),
        "ecos": run("ecos_system", ssp=ssp, h=h, steps=STEPS, outputs=outputs),
    }
    for master, result in runs.items():
        force, position = map(np.asarray, result["outputs"])
        times = _solve_times(master, result, h)
        assert np.all(np.isfinite(force)), master
        assert position.tolist() == [wheel.position(t) for t in times], master  # x: the time stamp, exactly
        _assert_monolithic(kernel, wheel, force, times, f"{master}, {runtime} rail")


def test_wheel_outputs_after_a_step_are_the_values_at_its_end(kernel, one_wheel: dict) -> None:
    """FMI: what a master reads after doStep(t, h) is the value at t + h. A fixed-step fmpy run (RailTrack +
    Wheel, 772 Hz roughness) against the monolithic solution, each of whose samples is computed at its own time t
    (the wheel at x0 + v t) from the static equilibrium at t = 0: every output read at master time t_k + h
    equals the monolithic value at that time (F and z within the error model above, x exactly), and the start
    values read before the first step are that equilibrium. The old Wheel, which solved at the step's start t
    (its outputs one step late), is 2.3e-2 of the peak force off here (11 % of the dynamic amplitude)."""
    h, frequency = SETTINGS.dt, 772.0
    wheel = WheelParameters(**_wheel_start(1e-5, frequency))
    ssp = Path(one_wheel["ssp"])
    result = run("fmpy_system", rail=str(ssp.with_name(ssp.stem + "_RailTrack.fmu")),
                 wheels=[str(ssp.with_name(ssp.stem + "_Wheel.fmu"))], h=h, steps=STEPS,
                 wheel_start=[_wheel_start(1e-5, frequency)])
    t = np.asarray(result["t"])
    assert t.tolist() == [k * h + h for k in range(STEPS)]  # the master's time after each step
    monolithic, gains = _monolithic_reference(kernel, wheel, t.tolist())
    assert monolithic["t"].tolist() == t.tolist()  # the monolithic sample of each master time
    for quantity in ("F", "z"):
        reference = monolithic[quantity]
        error = np.max(np.abs(np.asarray(result[quantity][0]) - reference)) / np.max(np.abs(reference))
        limit = SAFETY * gains[quantity] * CROSS_RUNTIME_BOUND
        assert error < limit, f"{quantity}: {error:.2e} of its peak at the same time, error model allows {limit:.2e}"
    assert np.asarray(result["x"][0]).tolist() == [wheel.position(time) for time in t]  # x(t_k + h), exactly
    # before the first step: the start values at t = 0, the static equilibrium the monolithic solution starts from
    force, position, z = result["start"][0]
    stream = coupled.RailStream(kernel, 1)
    stream.start([wheel.static_load], [wheel.position(0.0)], speeds=[wheel.speed])
    c0, c1 = stream.compliances(0, [wheel.speed])
    rail = stream.predicted(0, [wheel.speed])[0] + (c0[0] + c1[0]) * wheel.static_load
    assert (force, position) == (wheel.static_load, wheel.position(0.0))
    assert abs(z - static_state(wheel, rail, position).z) < SAFETY * CROSS_RUNTIME_BOUND * abs(z)


def test_loss_of_contact_is_handled(kernel, one_wheel: dict) -> None:
    """2e-4 m roughness at 772 Hz: the wheel leaves the rail and lands again; no NaN, no failure."""
    h = SETTINGS.dt
    wheel = WheelParameters(**_wheel_start(2e-4, 772.0))
    monolithic = simulate_monolithic(kernel, [wheel], STEPS * h)["F"][:, 0]
    assert np.all(np.isfinite(monolithic)) and monolithic.min() == 0.0 and monolithic.max() > 0
    ssp = Path(one_wheel["ssp"]).with_name("rough.ssp")
    build_coupled_system(system="one_wheel", out=ssp, wheel=wheel, settings=SETTINGS, progress=False)
    force = np.asarray(run("libcosim_system", ssp=str(ssp), h=h, steps=STEPS, outputs=[["wheel1", "F"]])["outputs"][0])
    assert np.all(np.isfinite(force)) and np.all(force >= 0) and np.any(force == 0)


def test_naive_coupling_is_visibly_off(kernel, one_wheel: dict) -> None:
    """The naive explicit exchange (rail w one step late, explicit wheel) misses the monolithic force by >5 %."""
    h = SETTINGS.dt
    wheel = WheelParameters(**_wheel_start(1e-5, 772.0))
    ssp = Path(one_wheel["ssp"])
    naive = run("fmpy_system", rail=str(ssp.with_name(ssp.stem + "_RailTrack.fmu")),
                wheels=[str(ssp.with_name(ssp.stem + "_Wheel.fmu"))], h=h, steps=STEPS, implicit=False,
                wheel_start=[_wheel_start(1e-5, 772.0)])
    monolithic = _monolithic_reference(kernel, wheel, naive["t"])[0]["F"]  # at the same times t_k + h
    error = np.max(np.abs(np.asarray(naive["F"][0]) - monolithic)) / ((monolithic.max() - monolithic.min()) / 2)
    assert error > 0.05, error


def test_smooth_rail_starts_without_a_drop(one_wheel: dict) -> None:
    """No roughness, 40 m/s: the contact force starts at P0 (no drop transient) and then only follows
    the sleeper-passing modulation; and the master can still set wheel parameters as initial values."""
    h, load = SETTINGS.dt, WheelParameters().static_load
    force = np.asarray(run("libcosim_system", ssp=one_wheel["ssp"], h=h, steps=200,
                           outputs=[["wheel1", "F"]])["outputs"][0])
    assert np.max(np.abs(force[:20] - load)) < 0.01 * load
    heavier = np.asarray(run("libcosim_system", ssp=one_wheel["ssp"], h=h, steps=20, outputs=[["wheel1", "F"]],
                             initial=[["wheel1", "static_load", 80000.0]])["outputs"][0])
    assert np.max(np.abs(heavier - 80000.0)) < 0.01 * 80000.0


def test_wheel_fmu_refuses_bad_parameters(one_wheel: dict) -> None:
    ssp = Path(one_wheel["ssp"])
    result = run("wheel_bad_mass", fmu=str(ssp.with_name(ssp.stem + "_Wheel.fmu")))
    assert result["status"] == 3  # fmi2Error
    assert any("mass must be > 0" in line for line in result["_log"])


def test_coupled_state_save_restore_and_serialize(one_wheel: dict) -> None:
    ssp = Path(one_wheel["ssp"])
    result = run("wheel_states", rail=str(ssp.with_name(ssp.stem + "_RailTrack.fmu")),
                 wheel=str(ssp.with_name(ssp.stem + "_Wheel.fmu")), h=SETTINGS.dt, steps=40,
                 wheel_start=_wheel_start(1e-5, 772.0))
    assert result["again"] == result["once"]  # bit-identical after restoring both FMUs
    assert result["other"] == result["once"]  # and in new instances from the serialized states


def test_bogie_system_runs_and_couples_the_wheels(tmp_path: Path) -> None:
    """The bogie SSP in libcosim: with roughness under both wheels, the rear wheel's force differs when
    the rail's cross terms are switched off (SSP parameter), i.e. the coupling is real and switchable."""
    wheel = WheelParameters(**_wheel_start(1e-5, 772.0))
    forces = {}
    for coupled in (True, False):
        ssp = tmp_path / f"bogie_{coupled}.ssp"
        build_coupled_system(system="bogie", out=ssp, wheel=wheel, wheelbase=2.5, cross_coupling=coupled,
                             settings=SETTINGS, progress=False)
        out = run("libcosim_system", ssp=str(ssp), h=SETTINGS.dt, steps=300,
                  outputs=[["wheel1", "F"], ["wheel2", "F"]])["outputs"]
        forces[coupled] = np.asarray(out)
    assert np.all(np.isfinite(forces[True]))
    assert np.max(np.abs(forces[True][1] - forces[False][1])) > 1.0  # N: waves from the front wheel


def test_contact_root_is_exact_even_when_started_on_it() -> None:
    """Regression: the safeguarded Newton once returned a bisection midpoint when its guess was the root."""
    from railgreen.wheel import hertz_root

    wheel = WheelParameters()
    rng = np.random.default_rng(0)
    for _ in range(2000):
        slope = rng.uniform(1e-12, 1e-9)
        force = rng.uniform(0, 2 * wheel.static_load)
        base = (force / wheel.hertz_constant) ** (2 / 3) + slope * force * (1 + rng.uniform(-1e-15, 1e-15))
        root = hertz_root(base, slope, wheel.hertz_constant)
        assert abs(root - wheel.hertz_constant * max(base - slope * root, 0) ** 1.5) <= 1e-9 * max(root, 1.0)


@pytest.mark.slow
def test_monolithic_solution_is_converged_at_25_us(track: TrackParameters) -> None:
    """25 us against 12.5 us for 60 ms at 772 Hz, start-up included: within 1 % of the dynamic amplitude."""
    wheel = WheelParameters(**_wheel_start(1e-5, 772.0))
    coarse = simulate_monolithic(cached_kernel(track, SETTINGS, ROOT / ".cache" / "kernels")[0], [wheel], 0.06)["F"][:, 0]
    fine_kernel = cached_kernel(track, KernelSettings(dt=SETTINGS.dt / 2), ROOT / ".cache" / "kernels")[0]
    fine = simulate_monolithic(fine_kernel, [wheel], 0.06)["F"][::2, 0]
    amplitude = (fine[coarse.size // 2:].max() - fine[coarse.size // 2:].min()) / 2
    assert np.max(np.abs(coarse - fine)) < 0.01 * amplitude


@pytest.mark.slow
@pytest.mark.parametrize(("master", "frequency", "duration", "runtime"),
                         [("libcosim", 772.0, 1.0, "native"), ("ecos", 100.0, 1.0, "native"),
                          ("libcosim", 772.0, 0.25, "python")])
def test_long_runs_in_fixed_step_masters_stay_monolithic(kernel, one_wheel: dict, master: str, frequency: float,
                                                         duration: float, runtime: str) -> None:
    """The one-wheel SSP at 25 us: 1 s in libcosim (772 Hz roughness) and Ecos (100 Hz) with the native rail,
    0.25 s with the Python rail (the runtimes agree to 1e-12, test_native.py; the Python one costs ~1 ms a
    step): the monolithic force over the first 0.25 s (the identity is step by step; longer would only
    cost CI time), finite and without growth throughout."""
    h, steps, compared = SETTINGS.dt, int(round(duration / SETTINGS.dt)), int(round(0.25 / SETTINGS.dt))
    wheel = WheelParameters(**_wheel_start(1e-5, frequency))
    ssp = Path(one_wheel["ssp"]).with_name(f"one_wheel_{int(frequency)}_{runtime}.ssp")
    build_coupled_system(system="one_wheel", out=ssp, wheel=wheel, settings=SETTINGS, progress=False,
                         runtime=runtime)
    result = run(f"{master}_system", timeout=1200, ssp=str(ssp), h=h, steps=steps, outputs=[["wheel1", "F"]])
    force = np.asarray(result["outputs"][0])
    assert np.all(np.isfinite(force))
    _assert_monolithic(kernel, wheel, force[:compared], _solve_times(master, result, h)[:compared],
                       f"{master}, {runtime} rail, first 0.25 s")
    quarter = steps // 4
    assert np.ptp(force[-quarter:]) < 1.2 * np.ptp(force[quarter:2 * quarter])  # no growth: stable
