"""The models' reference CSVs (fmu_src/models/<Model>/<Model>_in.csv and <Model>_ref.csv, written by
``python -m railgreen.fmus.models.reference``): the committed files are the model's own Python result,
and every runtime in every master reproduces them from the input CSV.

Order at the communication points (the reference module's docstring): inputs of row 0 and start values in
initialization mode, outputs of row 0 after it; then set the inputs of row k, doStep(t_k, h), read row k+1.

Error model. RailTrack: the kernel is stored as float32, and a kernel rebuilt on another machine (another
BLAS) can round some factors to the neighbouring float32, ~6e-8 relative; the outputs are sums of such
factors times the forces, so committed file and fresh computation agree within 1e-6 of each column's peak
|value| (the reference's tolerance). An FMU built here carries the very kernel file the fresh computation
uses, so against that computation only summation order differs (C vs numpy): 1e-12 of the peak. Wheel: no
kernel, only double arithmetic and one Newton solve per step: 1e-12 of the peak everywhere (masters pass
t_k as k h (fmpy), whole nanoseconds (libcosim) or a sum of steps (Ecos): ~1e-15 apart). Inputs (numpy's
sin and products): 1e-12 of the peak.

Every FMU-loading call runs in a subprocess of its own (fmu_runner.run).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmu_runner import run

from railgreen.build import RUNTIMES, build_railtrack_fmu, build_wheel_fmu
from railgreen.fmus.models import reference

RAIL, WHEEL = reference.REFERENCES["RailTrack"], reference.REFERENCES["Wheel"]
MASTERS = ("fmpy_loop", "simulate_fmu", "libcosim", "ecos")
SAME_KERNEL = 1e-12  # relative to the peak: an FMU against the fresh computation on its own kernel file
INPUTS = 1e-12  # relative to the peak: input columns


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A kernel cache of this session: the fresh reference and the FMUs use a kernel built now."""
    return tmp_path_factory.mktemp("reference_kernels")


@pytest.fixture(scope="module")
def fresh(cache: Path) -> dict[str, tuple[dict, dict]]:
    """(inputs, outputs) per model, computed now with the model's Python code."""
    return {model: reference.compute(model, cache) for model in reference.REFERENCES}


@pytest.fixture(scope="module", params=RUNTIMES)
def rail_fmu(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, cache: Path) -> str:
    out = tmp_path_factory.mktemp(f"ref_{request.param}") / "RailTrack.fmu"
    return build_railtrack_fmu(**RAIL.build, out=out, cache_dir=cache, progress=False, runtime=request.param)["fmu"]


@pytest.fixture(scope="module")
def wheel_fmu(tmp_path_factory: pytest.TempPathFactory) -> str:
    return build_wheel_fmu(out=tmp_path_factory.mktemp("ref_wheel") / "Wheel.fmu", **WHEEL.build)["fmu"]


def _worst(expected: dict[str, np.ndarray], actual: dict[str, np.ndarray], first: int = 0) -> dict[str, float]:
    """Per output column: max |difference| over the peak |expected|, from row `first` on."""
    return reference.differences({n: v[first:] for n, v in expected.items() if n != "time"}, actual)


def _master(master: str, ref: reference.Reference, fmu: str) -> tuple[dict[str, np.ndarray], int]:
    """The FMU's outputs in one master, driven by the model's input CSV; and the row they start at
    (libcosim initializes in its first step: it shows no outputs of t = 0)."""
    common = {"fmu": fmu, "h": ref.step, "outputs": list(ref.outputs)}
    inputs = {n: v.tolist() for n, v in reference.read_csv(ref.input_file).items() if n != "time"}
    first = 0
    if master == "fmpy_loop":
        result = run("reference_loop", input_csv=str(ref.input_file), start=ref.start, **common)
    elif master == "simulate_fmu":
        result = run("simulate_csv", input_csv=str(ref.input_file), start=ref.start, **common)
        assert result["time"] == reference.read_csv(ref.reference_file)["time"].tolist()
    elif master == "ecos":  # this order, with the outputs after initialization as row 0
        result = run("ecos", inputs=inputs, start=ref.start, with_start=True, **common)
    else:  # libcosim: this order, outputs after every step (rows 1..n-1)
        result = run("libcosim", inputs=inputs, start=ref.start, **common)
        first = 1
    return dict(zip(ref.outputs, map(np.array, result["outputs"]))), first


@pytest.mark.parametrize("model", list(reference.REFERENCES))
def test_committed_csvs_are_the_fresh_reference(model: str, fresh: dict) -> None:
    ref = reference.REFERENCES[model]
    inputs, outputs = fresh[model]
    for path, columns, tolerance in ((ref.input_file, inputs, INPUTS), (ref.reference_file, outputs, ref.tolerance)):
        text = path.read_text().splitlines()
        assert text[0] == ",".join(columns), path.name
        assert 2 <= len(text) - 1 <= 401 and len(columns) <= 5, path.name  # small files
        assert all(v == repr(float(v)) for line in text[1:] for v in line.split(",")), path.name  # 17 digits, repr
        committed = reference.read_csv(path)
        assert committed["time"].tolist() == (ref.step * np.arange(ref.rows)).tolist(), path.name  # t_k = k h
        worst = reference.differences(columns, committed)
        assert max(worst.values()) <= tolerance, (path.name, worst)


@pytest.mark.parametrize("master", MASTERS)
def test_railtrack_reproduces_its_reference_in_every_master(rail_fmu: str, master: str, fresh: dict) -> None:
    got, first = _master(master, RAIL, rail_fmu)
    committed = _worst(reference.read_csv(RAIL.reference_file), got, first)
    assert max(committed.values()) <= RAIL.tolerance, committed
    same_kernel = _worst(fresh["RailTrack"][1], got, first)
    assert max(same_kernel.values()) <= SAME_KERNEL, same_kernel


@pytest.mark.parametrize("master", MASTERS)
def test_wheel_reproduces_its_reference_in_every_master(wheel_fmu: str, master: str) -> None:
    got, first = _master(master, WHEEL, wheel_fmu)
    worst = _worst(reference.read_csv(WHEEL.reference_file), got, first)
    assert max(worst.values()) <= WHEEL.tolerance, worst


def test_the_order_matters(rail_fmu: str) -> None:
    """Reading the rail's outputs after setting the inputs of their own time (direct feedthrough) is another
    result: the reference fixes the masters' order, and the comparison tells the two apart."""
    inputs = {n: v.tolist() for n, v in reference.read_csv(RAIL.input_file).items() if n != "time"}
    result = run("drive", fmu=rail_fmu, inputs=inputs, h=RAIL.step, outputs=list(RAIL.outputs), order="set_then_get")
    worst = _worst(reference.read_csv(RAIL.reference_file), dict(zip(RAIL.outputs, map(np.array, result["outputs"]))))
    assert min(worst.values()) > 100 * RAIL.tolerance, worst
