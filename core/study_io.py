"""A study's files: one JSON record per run (written atomically, read back on resume), per-run time series (NetCDF),
and the tables made from the records: ``results.csv`` / ``results.parquet`` (one row per run) and ``spectra.csv``
(one row per run, contact and one-third-octave band)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .kernel import KERNEL_QUANTITIES, SLEEPER_QUANTITIES
from .study import Run

SPECTRUM = "spectrum"  # the record's key of the contacts' one-third-octave spectra: {contact: [[centre Hz, rms N]]}


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write ``path`` whole or not at all: a temporary file beside it, then renamed over it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=f".{path.name}.", delete=False) as handle:
        handle.write(data.encode() if isinstance(data, str) else data)
    os.replace(handle.name, path)


def read_records(folder: Path) -> dict[str, dict]:
    """The run records in ``folder`` by run id (a file that cannot be read is skipped: that run runs again)."""
    records = {}
    for path in sorted(Path(folder).glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("run_id") == path.stem and "status" in record:
            records[path.stem] = record
    return records


def write_series(path: Path, series: dict[str, np.ndarray], record: dict) -> None:
    """A run's time series as NetCDF (xarray, NetCDF-3 by scipy): F (N) and w (m) over time (s) and contact; with
    sleepers (``x_sleeper``, m) Q_pad, Q_ballast (N) and z_sleeper (m) over time and sleeper (1, 2, ...; coordinate
    x_sleeper); the run's values as attributes."""
    import xarray as xr

    contacts = np.arange(1, series["F"].shape[1] + 1)
    sleepers = np.asarray(series.get("x_sleeper", ()), float)
    variables = {"F": (("time", "contact"), series["F"], {"units": "N", "long_name": "contact force, positive "
                                                          "pressing the rail down"}),
                 "w": (("time", "contact"), series["w"], {"units": "m", "long_name": "rail displacement at the "
                                                          "contact, positive down"})}
    for quantity in SLEEPER_QUANTITIES if sleepers.size else ():
        unit, meaning = KERNEL_QUANTITIES[quantity]
        variables[quantity] = (("time", "sleeper"), series[quantity], {"units": unit, "long_name": meaning})
    sleeper_coords = ({"sleeper": np.arange(1, sleepers.size + 1),
                       "x_sleeper": ("sleeper", sleepers, {"units": "m", "long_name": "sleeper position"})}
                      if sleepers.size else {})
    data = xr.Dataset(variables,
                      coords={"time": ("time", series["t"], {"units": "s"}), "contact": contacts, **sleeper_coords},
                      attrs={k: (int(v) if isinstance(v, bool) else v) for k, v in record.items()
                             if isinstance(v, (int, float, str)) and k != SPECTRUM})
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        partial = Path(tmp) / path.name
        data.to_netcdf(partial, engine="scipy")
        os.replace(partial, path)


def write_tables(out: Path, runs: list[Run], swept: list[str]) -> None:
    """results.csv, results.parquet and spectra.csv from the records of ``runs`` that are finished, in the study's
    order: the run id, the swept values, then the answers, status, error and the run's time (s)."""
    import pandas as pd

    records = read_records(out / "runs")
    rows = [records[run.run_id] for run in runs if run.run_id in records]
    if not rows:
        return
    table = pd.DataFrame([{k: v for k, v in row.items() if k != SPECTRUM} for row in rows])
    first = ["run_id", *[name for name in swept if name in table]]
    last = [name for name in ("status", "error", "seconds") if name in table]
    answers = [c for c in table.columns if c not in first and c not in last and c not in _fixed(table, swept)]
    table = table[first + answers + last]
    atomic_write(out / "results.csv", table.to_csv(index=False))
    atomic_write(out / "results.parquet", table.to_parquet(index=False))
    spectra = [{"run_id": row["run_id"], "contact": int(contact), "band_centre_Hz": centre, "F_rms_N": rms}
               for row in rows for contact, bands in row.get(SPECTRUM, {}).items() for centre, rms in bands]
    if spectra:
        atomic_write(out / "spectra.csv", pd.DataFrame(spectra).to_csv(index=False))


def _fixed(table, swept: list[str]) -> list[str]:
    """The run's input values that are not swept: they are in the study file, not in the table."""
    from .study import EXCITATIONS, SWEPT_SETTINGS, VEHICLE_QUANTITIES

    inputs = {*VEHICLE_QUANTITIES, *SWEPT_SETTINGS, "excitation.kind", *(f"excitation.{p}" for e in EXCITATIONS.values() for p in e)}
    return [c for c in table.columns if c in inputs and c not in swept]
