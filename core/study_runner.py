"""Running a study on Dask: the FMUs built once per distinct rail, one co-simulation per run, one result file per run.

:func:`run_study` expands a :class:`~railgreen.study.Study` into runs, reads back the runs an earlier call finished
(``OUT/runs/<id>.json``), builds what the others need (the example vehicle FMUs, one RailContact FMU per distinct
excitation profile, the kernel from the cache), and runs them on a Dask cluster: a ``LocalCluster`` of single-threaded
worker processes by default, or the scheduler at an address. A worker gets the FMUs as bytes (scattered once) and
unzips each once per process, so nothing but the client's folder needs to be shared. Each finished run is written at
once, atomically (a temporary file renamed): an interruption loses only the runs in flight, and the next call goes on
from there. A run that fails (a refused parameter, a diverging vehicle) is a result too, with its status and error;
``retry_failed`` runs those again. The tables (``results.csv``, ``results.parquet``, ``spectra.csv``) are written from
the result files at the end, also after an interruption.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
import zipfile
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from fmpy import read_model_description

from .build import DEFAULT_CACHE as KERNEL_CACHE
from .build import build_contact_fmu
from .kernel_build import cached_kernel
from .contact import ContactParameters
from .cosim import run_vehicle_on_rail
from .study import ALIASES, VEHICLE_QUANTITIES, Run, Study
from .track import TrackParameters, read_defects
from .study_excitation import RunProfiles, run_profiles
from .vehicles import CONTRACT_MODELS
from .study_io import atomic_write, read_records, write_series, write_tables

ANSWERS = ("F_max", "F_min", "P1", "P2", "F_rms", "loss_time", "w_max")  # the run's answers (railgreen.study_answers)


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (picklable). Times s, forces N, lengths m."""

    run_id: str
    values: dict[str, object]
    contract: str
    step: float
    steps: int
    rail_key: str
    vehicle_key: str
    vehicle_names: dict[str, str]
    contacts_per_vehicle: int
    rail_start: dict[str, object]
    vehicle_starts: tuple[dict[str, object], ...]
    static_force: float
    impact: float | None  # m: a defect's impact point (railgreen.study_excitation.RunProfiles)
    wheel_circumference: float | None  # m: the wheel profile's, if the defect is on the wheel (contact 1)
    phase: float
    settle: float
    series: bool
    reference: bool
    sleepers: tuple[float, ...] = ()  # m: the rail's sleeper outputs (Q_pad[k], Q_ballast[k], z_sleeper[k]) recorded


def run_study(study: Study, out: Path, *, workers: int | None = None, scheduler: str | None = None,
              retry_failed: bool = False, progress: bool = True) -> dict[str, int]:
    """Run every run of ``study`` not finished in ``out`` and write the tables; returns the counts of runs read
    back, run, failed and lost (a worker died: not written, run again next time)."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    atomic_write(out / "study.json", json.dumps(study.summary(), indent=1, default=str))
    runs = study.runs()
    done = {i: r for i, r in read_records(out / "runs").items() if i in {run.run_id for run in runs}}
    if retry_failed:
        done = {i: r for i, r in done.items() if r["status"] == "ok"}
    todo = [run for run in runs if run.run_id not in done]
    counts = {"runs": len(runs), "read back": len(done), "run": 0, "failed": 0, "lost": 0}
    try:
        if todo:
            counts.update(execute(study, todo, out, workers=workers, scheduler=scheduler, progress=progress))
    finally:
        write_tables(out, runs, swept_names(study, runs))
    return counts


def swept_names(study: Study, runs: list[Run]) -> list[str]:
    """The values that differ between the runs (the table's first columns), in the study file's order."""
    names = [*study.grid, *(["draw"] if study.draws else []), *study.draws.get("vary", {})]
    varying = [k for k in runs[0].values if len({repr(r.values.get(k)) for r in runs}) > 1]
    return list(dict.fromkeys([*names, *varying]))


def execute(study: Study, todo: list[Run], out: Path, *, workers: int | None, scheduler: str | None,
            progress: bool) -> dict[str, int]:
    """Run ``todo`` on the cluster, writing each result as it arrives; the rail FMUs not in OUT/fmus yet are built
    there too, as tasks the runs wait for (a study's first runs start while its other excitations build)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    profiles = run_profiles(study, todo)  # every excitation built (and checked) before anything runs
    rails = {run.run_id: RailFmu(profiles[run.run_id], Path(str(run.values["track"])), study) for run in todo}
    vehicle_fmu = study.vehicle.fmu or vehicle_fmus(out)[CONTRACT_MODELS[study.contract]]
    vehicle_parameters = parameter_names(vehicle_fmu)
    for track in {rail.track for rail in rails.values()}:  # the kernels, once, here: the build tasks read them
        cached_kernel(TrackParameters.from_toml(track), study.kernel, KERNEL_CACHE, progress=progress)
    counts = {"run": 0, "failed": 0, "lost": 0}
    with dask_client(workers, scheduler) as client:
        fmus, builds = rail_fmus(client, study, rails.values(), out)
        vehicle = client.scatter(vehicle_fmu.read_bytes())
        runs = {client.submit(execute_run, run_task(study, run, rails[run.run_id], vehicle_parameters),
                              fmus[rails[run.run_id].key],
                              vehicle, key=f"run-{run.run_id}-{time.time_ns()}"): run for run in todo}
        bar = tqdm(total=len(runs), desc="runs", unit="run", disable=not progress)
        for future in as_completed([*runs, *builds]):
            if future in builds:
                if future.status == "finished":
                    atomic_write(builds[future], future.result())
                continue
            try:
                record, series = future.result()
            except Exception as err:
                if fmus[rails[runs[future].run_id].key].status != "error":  # the worker died: run again next time
                    counts["lost"] += 1
                    bar.write(f"run lost ({type(err).__name__}: {err}); it runs again when the study is resumed")
                    bar.update()
                    continue
                record, series = failed_record(runs[future], f"its rail FMU was not built: {err}"), None
            if series is not None:
                write_series(out / "series" / f"{record['run_id']}.nc", series, record)
            atomic_write(out / "runs" / f"{record['run_id']}.json", json.dumps(record, default=float))
            counts["run"] += 1
            counts["failed"] += record["status"] != "ok"
            bar.update()
        bar.close()
    return counts


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Iterator[object]:
    """A Dask client: of the scheduler at ``scheduler``, or of a LocalCluster of ``workers`` single-threaded worker
    processes (default: one per core), closed afterwards."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per worker process, inherited
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        yield client


def vehicle_fmus(out: Path) -> dict[str, Path]:
    """The example vehicle FMUs in OUT/fmus/vehicles (built once)."""
    from .vehicles import build_vehicle_fmus

    folder = out / "fmus" / "vehicles"
    paths = {model: folder / f"{model}.fmu" for model in CONTRACT_MODELS.values()}
    if not all(p.exists() for p in paths.values()):
        paths = build_vehicle_fmus(folder)
    return paths


@dataclass(frozen=True)
class RailFmu:
    """A run's RailContact FMU: its excitation's tables on its track, for the study's contract, contacts and kernel;
    ``key`` names the FMU file (an FMU kept in OUT/fmus is reused only for the same of all of them)."""

    profiles: RunProfiles
    track: Path
    study: Study

    @cached_property  # the track file is read once per rail, not at every use of the key
    def key(self) -> str:
        track = TrackParameters.from_toml(self.track)
        defects = read_defects(self.track, track.d)  # not in the parameters' hash: a track file's [[defect]] tables
        built = [self.study.contract, self.study.contacts(), repr(self.study.kernel), track.content_hash(),
                 *([repr(defects)] if defects else []), *([self.study.sleepers] if self.study.sleepers else [])]
        return f"{self.profiles.key}-{hashlib.sha256(repr(built).encode()).hexdigest()[:8]}"


def rail_fmus(client, study: Study, rails: Iterable[RailFmu], out: Path) -> tuple[dict[str, object], dict[object, Path]]:
    """Per distinct rail key the future of its FMU's bytes: scattered from OUT/fmus/rail-<key>.fmu where that is
    complete, else a build task on the cluster; and the build futures with the file each one's FMU goes to."""
    fmus, builds = {}, {}
    for key, rail in {rail.key: rail for rail in rails}.items():
        path = out / "fmus" / f"rail-{key}.fmu"
        if valid_zip(path):
            fmus[key] = client.scatter(path.read_bytes())
        else:
            fmus[key] = client.submit(build_rail, study.contract, rail.track.read_text(), study.kernel, study.contacts(),
                                      rail.profiles, str(KERNEL_CACHE.resolve()), study.sleepers,
                                      key=f"build-{key}-{time.time_ns()}")
            builds[fmus[key]] = path
    return fmus, builds


def build_rail(contract: str, track_toml: str, settings, contacts: int, profiles: RunProfiles, cache_dir: str,
               sleepers: tuple[float, ...] = ()) -> bytes:
    """A RailContact FMU's bytes, built where this runs (a worker) from the track file's text (its [[defect]] tables
    included) and the tables, with the sleeper outputs at ``sleepers`` (m); the kernels come from ``cache_dir``
    (built there if missing)."""
    with tempfile.TemporaryDirectory(prefix="railgreen_rail_") as tmp:
        folder = Path(tmp)
        track = folder / "track.toml"
        track.write_text(track_toml)
        build_contact_fmu(contract=contract, track_file=track, contacts=contacts, out=folder / "RailContact.fmu",
                          settings=settings, cache_dir=Path(cache_dir), progress=False, sleepers=sleepers,
                          **profiles.write_tables(folder))
        return (folder / "RailContact.fmu").read_bytes()


def valid_zip(path: Path) -> bool:
    """Whether ``path`` is a complete zip file (a build interrupted before its rename leaves none)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.testzip() is None
    except (OSError, zipfile.BadZipFile):
        return False


def run_task(study: Study, run: Run, rail: RailFmu, vehicle_parameters: tuple[str, ...]) -> RunTask:
    """The worker's instructions for one run: the start values of each FMU (every quantity an FMU has a parameter
    for; a user's vehicle FMU only those the study file sets), the defect, the answers' span."""
    values = run.values
    quantities = {name: values[name] for name in VEHICLE_QUANTITIES}
    profile = rail.profiles
    rail_start = {**fmu_parameters(quantities, RAIL_PARAMETERS), "cross_coupling": bool(values["cross_coupling"]),
                  **profile.rail_parameters}
    if study.vehicle.fmu is not None:
        quantities = {k: v for k, v in quantities.items() if k in study.explicit or k == "speed"}
    vehicle_start = fmu_parameters(quantities, vehicle_parameters)
    starts = tuple({**vehicle_start, **({"x0": x0} if "x0" in vehicle_parameters else {})} for x0 in study.x0)
    return RunTask(run_id=run.run_id, values=values, contract=study.contract, step=study.run["step"],
                   steps=int(round(study.run["duration"] / study.run["step"])), rail_key=rail.key,
                   vehicle_key=str(study.vehicle.fmu or CONTRACT_MODELS[study.contract]),
                   vehicle_names=study.vehicle.names, contacts_per_vehicle=study.vehicle.contacts,
                   rail_start=rail_start, vehicle_starts=starts,
                   static_force=values["static_load"] + values["wheel_mass"] * values["gravity"],
                   impact=profile.impact, phase=profile.phase,
                   wheel_circumference=None if profile.wheel is None else float(profile.wheel[0][-1]),
                   settle=study.run["settle"], series=study.run["series"], reference=study.run["reference"],
                   sleepers=study.sleepers)


#: the RailContact FMU's parameters the study's quantities may set (railgreen.contact.ContactParameters)
RAIL_PARAMETERS = tuple(f.name for f in fields(ContactParameters))


def parameter_names(fmu: Path) -> tuple[str, ...]:
    """The names of an FMU's parameters (causality parameter)."""
    return tuple(v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "parameter")


def fmu_parameters(quantities: dict[str, object], names: tuple[str, ...]) -> dict[str, object]:
    """The FMU's start values of the study's quantities: each under its own name or its alias's
    (:data:`railgreen.study.ALIASES`), if the FMU has that parameter."""
    values = {}
    for name, value in quantities.items():
        target, factor = (name, 1.0) if name in names else ALIASES.get(name, (None, 1.0))
        if target in names:
            values[target] = float(value) * factor
    return values


def failed_record(run: Run, error: str) -> dict[str, object]:
    """The record of a run that could not be run."""
    return {"run_id": run.run_id, **run.values, **failure(error), "seconds": 0.0}


def failure(error: str) -> dict[str, object]:
    """A failed run's answers (NaN), status and error."""
    return {**{name: float("nan") for name in ANSWERS}, "status": "failed", "error": error}


def execute_run(task: RunTask, rail_fmu: bytes, vehicle_fmu: bytes) -> tuple[dict, dict | None]:
    """One run on a worker: the co-simulation and its answers; a failure is recorded, not raised."""
    from .study_answers import answers_of, reference_error

    started = time.perf_counter()
    record: dict[str, object] = {"run_id": task.run_id, **task.values}
    series = None
    try:
        rail, vehicle = unzipped(task.rail_key, rail_fmu), unzipped(task.vehicle_key, vehicle_fmu)
        result = run_vehicle_on_rail(rail, [vehicle] * len(task.vehicle_starts), task.contract, task.step, task.steps,
                                     rail_start=task.rail_start, vehicle_starts=list(task.vehicle_starts),
                                     contacts_per_vehicle=task.contacts_per_vehicle, vehicle_names=task.vehicle_names,
                                     sleepers=len(task.sleepers))
        record.update(answers_of(result, task))
        if task.reference:
            record.update(reference_error(result, task, rail))
        record.update(status="ok", error="")
        series = {**result, "x_sleeper": np.array(task.sleepers)} if task.series else None
    except Exception as err:  # any failure of one run is that run's result; the others go on
        record.update(failure(f"{type(err).__name__}: {err}"))
    record["seconds"] = time.perf_counter() - started
    return record, series


_UNZIPPED: dict[str, str] = {}  # per worker process: FMU key -> its unzipped folder (unzipped once)


def unzipped(key: str, blob: bytes) -> str:
    """The folder the FMU ``blob`` is unzipped to in this process (once per key)."""
    from .cosim import extracted

    if key not in _UNZIPPED:
        with tempfile.NamedTemporaryFile(suffix=".fmu", delete=False) as handle:
            handle.write(blob)
        try:
            _UNZIPPED[key] = extracted(handle.name)
        finally:
            os.unlink(handle.name)
    return _UNZIPPED[key]


def study_counts_line(counts: dict[str, int]) -> str:
    """One line: how many runs were read back, run, failed and lost."""
    return (f"{counts['runs']} runs: {counts['read back']} read back, {counts['run']} run ({counts['failed']} failed)"
            + (f", {counts['lost']} lost (run again to resume)" if counts["lost"] else ""))

