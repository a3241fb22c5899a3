"""A run's answers from its time series: per contact (railgreen.answers) and the run's worst, the dynamic force's
one-third-octave spectrum, and on request the error against the monolithic solution of the same vehicle and track."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .answers import run_answers
from .excitation import resolved_bands, third_octave_spectrum
from .kernel import SLEEPER_QUANTITIES
from .study_io import SPECTRUM
from .vehicles import CONTRACT_MODELS

#: how the contacts' answers make the run's: the worst over the contacts
WORST = {"F_max": np.nanmax, "F_min": np.nanmin, "P1": np.nanmax, "P2": np.nanmax, "F_rms": np.nanmax,
         "loss_time": np.nanmax, "w_max": np.nanmax}


def answers_of(result: dict[str, np.ndarray], task) -> dict[str, object]:
    """The run's answers (the worst over its contacts), each contact's (``F_max_1``, ...), and the contacts'
    spectra of F - F0 over the analysed span (from task.settle after the first step)."""
    t, force = result["t"], result["F"]
    impacts = defect_times(task, result["x_start"], result["v_start"])
    per_contact = [run_answers(t, force[:, i], result["w"][:, i], task.static_force, defect_time=impacts[i],
                               transient=task.settle) for i in range(force.shape[1])]
    kept = t >= t[0] + task.settle
    record: dict[str, object] = {}
    for name, worst in WORST.items():
        values = np.array([a[name] for a in per_contact], dtype=float)
        record[name] = float(worst(values)) if np.any(np.isfinite(values)) else float("nan")
    for i, answers in enumerate(per_contact):
        record.update({f"{name}_{i + 1}": float(value) for name, value in answers.items()})
    record.update(sleeper_answers(result, kept))
    resolved = resolved_bands(int(np.count_nonzero(kept)), task.step).size > 0  # a short run has no spectrum
    record[SPECTRUM] = {str(i + 1): np.column_stack(third_octave_spectrum(force[kept, i] - task.static_force,
                                                                          task.step)).tolist()
                        for i in range(force.shape[1])} if resolved else {}
    return record


def sleeper_answers(result: dict[str, np.ndarray], kept: np.ndarray) -> dict[str, float]:
    """Per recorded sleeper k (1, 2, ...) the largest of each sleeper quantity over the kept steps: ``Q_pad_max_k``,
    ``Q_ballast_max_k`` (N, compression positive) and ``z_sleeper_max_k`` (m, down); none without sleepers."""
    return {sleeper_answer(quantity, k): float(np.max(result[quantity][kept, k - 1]))
            for quantity in SLEEPER_QUANTITIES if quantity in result
            for k in range(1, result[quantity].shape[1] + 1)}


def sleeper_answer(quantity: str, sleeper: int) -> str:
    """The results column of a sleeper quantity's peak at sleeper ``sleeper`` (from 1): ``Q_ballast_max_2``."""
    return f"{quantity}_max_{sleeper}"


def defect_times(task, x_start: np.ndarray, v_start: np.ndarray) -> list[float | None]:
    """When each contact (its start position m and speed m/s) first reaches the defect's impact point (s; None: no
    defect, or never): a rail defect ahead of it; a wheel profile's, on contact 1 only, as the wheel rolls."""
    if task.impact is None:
        return [None] * len(x_start)
    if task.wheel_circumference is not None:
        first = ((task.impact - task.phase) % task.wheel_circumference) / v_start[0]
        return [first, *([None] * (len(x_start) - 1))]
    return [(task.impact - x) / v if v > 0 and task.impact >= x else None for x, v in zip(x_start, v_start)]


def reference_error(result: dict[str, np.ndarray], task, rail_folder: str) -> dict[str, float]:
    """The largest contact-force difference from the monolithic solution (railgreen.coupled) of the same half bogie
    on the FMU's own kernel and roughness, over the run, of the monolithic dynamic amplitude max |F - F0|."""
    from .contact import ContactParameters, Roughness, read_roughness
    from .coupled import HalfBogie, simulate_vehicle_monolithic
    from .kernel import GreenKernel

    if len(task.vehicle_starts) != 1 or task.vehicle_key not in CONTRACT_MODELS.values():
        raise ValueError("the monolithic reference is the example half bogie's: run.reference needs the example "
                         "vehicle and one x0")
    resources = Path(rail_folder) / "resources"
    kernel = GreenKernel.load(resources / "kernel.bin")
    table = resources / "roughness.csv"
    roughness = Roughness(*read_roughness(table)) if table.exists() else Roughness()
    v = task.values
    bogie = HalfBogie(frame_mass=v["frame_mass"], frame_pitch_inertia=v["frame_pitch_inertia"],
                      semi_wheelbase=v["wheelbase"] / 2, speed=v["speed"], x0=task.vehicle_starts[0]["x0"],
                      contact=ContactParameters(mass=v["wheel_mass"], static_load=v["static_load"],
                                                hertz_constant=v["hertz_constant"],
                                                suspension_stiffness=v["suspension_stiffness"],
                                                suspension_damping=v["suspension_damping"], gravity=v["gravity"]))
    reference = simulate_vehicle_monolithic(kernel, bogie, task.step * task.steps, roughness,
                                            cross_coupling=bool(task.rail_start["cross_coupling"]))
    samples = int(round(task.step / kernel.dt))
    at_steps = reference["F"][samples::samples][: task.steps]
    dynamic = float(np.max(np.abs(reference["F"] - task.static_force)))
    return {"F_max_reference": float(np.max(reference["F"])),
            "error_reference": float(np.max(np.abs(result["F"] - at_steps)) / dynamic)}
