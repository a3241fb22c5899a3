"""The RailTrack FMU: build, model description, accuracy against the offline solution, FMI behaviour.

FMUs are built in-process (pythonfmu's builder runs in a process of its own and only imports the slave class);
every test that loads an FMU binary runs it in a subprocess of its own through tests/fmu_runner.py.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmu_runner import run

from railgreen import paper_track
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
from railgreen.moving_load import moving_load_response, moving_receiver_response
from railgreen.receptance import static_receptance

from railgreen import build
from railgreen.build import RUNTIMES, build_railtrack_fmu, write_ssp

COARSE = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ)  # 1000 lags: fast, same physics
SPEED = 40.0


@pytest.fixture(scope="session")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("kernels")


@pytest.fixture(scope="session", params=RUNTIMES)
def single(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, cache: Path) -> dict:
    """One contact and an observer at O; every test using it runs with both runtimes."""
    out = tmp_path_factory.mktemp("fmu") / "RailTrack.fmu"
    return build_railtrack_fmu(contacts=1, observers=(0.0,), out=out, settings=COARSE, cache_dir=cache,
                               initial_positions=(0.0,), progress=False, runtime=request.param)


@pytest.fixture(scope="session", params=RUNTIMES)
def pair(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, cache: Path) -> dict:
    out = tmp_path_factory.mktemp("fmu2") / "RailTrack2.fmu"
    return build_railtrack_fmu(contacts=2, out=out, settings=COARSE, cache_dir=cache, progress=False,
                               runtime=request.param)


def _sliding(n: int, dt: float, start: float, speed: float, freq: float | None) -> tuple[np.ndarray, np.ndarray]:
    t = dt * np.arange(n)
    force = np.ones(n) if freq is None else np.sin(2 * np.pi * freq * t)
    return force, start + speed * t


def test_build_is_valid_small_and_documented(single: dict) -> None:
    assert single["problems"] == []
    assert single["bytes"] < 20e6
    assert single["kernel_accuracy"] < 1e-3
    with zipfile.ZipFile(single["fmu"]) as z:
        md = ElementTree.fromstring(z.read("modelDescription.xml"))
        files = z.namelist()
    cs = md.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUstate"] == cs["canSerializeFMUstate"] == "true"
    assert cs["canInterpolateInputs"] == "true"  # fmi2SetRealInputDerivatives (tests/test_input_extrapolation.py)
    assert cs.get("maxOutputDerivativeOrder", "0") == "0"  # output derivatives are not provided
    variables = md.find("ModelVariables").findall("ScalarVariable")
    units = {u.get("name") for u in md.find("UnitDefinitions").findall("Unit")}
    for var in variables:
        assert var.get("description")
        real = var.find("Real")
        if real is not None:
            assert real.get("unit") in units, var.get("name")
    index = {var.get("name"): str(i + 1) for i, var in enumerate(variables)}
    outputs = {o.get("index"): o for o in md.find("ModelStructure/Outputs").findall("Unknown")}
    names = ["w[1]", "w_obs[1]", "w_pred[1]", "C0[1]", "C1[1]"]
    assert set(outputs) == {index[n] for n in names}
    for name in names:  # direct feedthrough, truthfully declared: w from F and x, the coupling terms from x
        expected = {index["F[1]"], index["x[1]"]} if name.startswith("w[") or name.startswith("w_obs") else {index["x[1]"]}
        assert set(outputs[index[name]].get("dependencies").split()) == expected, name
    assert md.find("ModelStructure/InitialUnknowns") is not None
    assert f"binaries/linux64/{cs['modelIdentifier']}.so" in files
    if single["runtime"] == "python":
        module = cs["modelIdentifier"].replace("RailTrack_", "railtrack_")
        assert f"resources/{module}.py" in files and cs["needsExecutionTool"] == "true"
    else:  # compiled C: the sources the FMU lists are in sources/, the kernel in resources/
        listed = [f.get("name") for f in md.find("CoSimulation/SourceFiles").findall("File")]
        assert listed and all(f"sources/{name}" in files for name in listed)
        assert "sources/railtrack_config.h" in files and "resources/kernel.bin" in files
        assert cs["needsExecutionTool"] == "false"


def test_builds_have_unique_module_names(single: dict, pair: dict) -> None:
    assert single["model_identifier"] != pair["model_identifier"]


def test_starts_in_static_equilibrium(single: dict) -> None:
    track = paper_track()
    n = 50
    result = run("drive", fmu=single["fmu"], inputs={"F[1]": [1.0] * n, "x[1]": [0.3] * n}, h=COARSE.dt,
                 outputs=["w[1]", "w_obs[1]"])
    w, w_obs = np.array(result["outputs"])
    expected = static_receptance(track, [0.3, 0.0], [0.3])[:, 0]
    np.testing.assert_allclose(w, expected[0], rtol=2e-4)
    np.testing.assert_allclose(w_obs, expected[1], rtol=2e-4)


@pytest.mark.parametrize("freq", [None, 772.0])
def test_matches_offline_moving_load(single: dict, freq: float | None) -> None:
    """40 m/s from -3 d: fixed observer at O (every sample) and the contact (a few samples)."""
    track, dt = paper_track(), COARSE.dt
    n, pre = 700, 2000
    force, path = _sliding(n, dt, -3 * track.d, SPEED, freq)
    result = run("drive", fmu=single["fmu"], inputs={"F[1]": force.tolist(), "x[1]": path.tolist()}, h=dt,
                 outputs=["w[1]", "w_obs[1]"])
    w, w_obs = np.array(result["outputs"])
    # offline: the same force preceded by 0.2 s standing at the start (the FMU's static start)
    history = np.concatenate([np.full(pre, force[0]), force])
    positions = np.concatenate([np.full(pre, path[0]), path])
    observer = moving_load_response(track, [0.0], history, positions, dt)[pre:, 0]
    assert np.max(np.abs(w_obs - observer)) < 5e-3 * np.max(np.abs(observer))
    samples = np.array([100, 350, 699])
    contact = moving_receiver_response(track, positions, history, positions, dt, pre + samples)
    assert np.max(np.abs(w[samples] - contact)) < 5e-3 * np.max(np.abs(w))


def test_second_contact_sees_the_first(pair: dict) -> None:
    """Two contacts 2.5 m apart, force on the front one only: the rear one's w is the transfer response."""
    track, dt = paper_track(), COARSE.dt
    n, pre = 400, 2000
    force, front = _sliding(n, dt, 0.0, SPEED, 772.0)
    rear = front - 2.5
    result = run("drive", fmu=pair["fmu"], h=dt, outputs=["w[1]", "w[2]"],
                 inputs={"F[1]": force.tolist(), "x[1]": front.tolist(), "F[2]": [0.0] * n, "x[2]": rear.tolist()})
    w_front, w_rear = np.array(result["outputs"])
    history = np.concatenate([np.zeros(pre), force])
    path = np.concatenate([np.full(pre, front[0]), front])
    rear_path = np.concatenate([np.full(pre, rear[0]), rear])
    samples = np.array([150, 250, 399])
    expected = moving_receiver_response(track, rear_path, history, path, dt, pre + samples)
    assert np.max(np.abs(w_rear[samples] - expected)) < 5e-3 * np.max(np.abs(expected))
    assert np.max(np.abs(w_rear)) > 0.02 * np.max(np.abs(w_front))  # the coupling is real, not numerical noise


def test_masters_agree(single: dict, tmp_path: Path) -> None:
    """fmpy (FMU2Slave loop, simulate_fmu), libcosim and Ecos (API and SSP): the same outputs."""
    dt, n = COARSE.dt, 120
    force, path = _sliding(n, dt, 0.0, SPEED, 300.0)
    inputs = {"F[1]": (1 + force).tolist(), "x[1]": path.tolist()}
    outputs = ["w[1]", "w_obs[1]"]
    ssp = write_ssp(system="rail", out=tmp_path / "rail.ssp", fmus={"RailTrack.fmu": Path(single["fmu"])})
    reference = np.array(run("drive", fmu=single["fmu"], inputs=inputs, h=dt, outputs=outputs,
                             order="get_then_set")["outputs"])
    simulated = np.array(run("simulate", fmu=single["fmu"], inputs=inputs, h=dt, outputs=outputs)["outputs"])
    np.testing.assert_allclose(simulated, reference, rtol=1e-9, atol=0)
    for master in ("libcosim", "ecos"):
        for source in ({"fmu": single["fmu"]}, {"ssp": str(ssp)}):
            got = np.array(run(master, inputs=inputs, h=dt, outputs=outputs, **source)["outputs"])
            np.testing.assert_allclose(got, reference[:, 1:], rtol=1e-9, atol=0, err_msg=f"{master} {source}")


def test_bad_steps_and_inputs_are_refused_with_a_message(single: dict) -> None:
    result = run("bad_inputs", fmu=single["fmu"], dt=COARSE.dt)
    for case in ("fractional_step", "negative_step", "zero_step", "nan_step", "nan_force", "inf_position"):
        assert result[case] == 3, case  # fmi2Error
    log = "\n".join(result["_log"])
    assert "integer multiple of the kernel time step" in log
    assert "F[1] = nan is not finite" in log and "x[1] = inf is not finite" in log
    before, after = result["after"]
    assert after == pytest.approx(before, rel=1e-6)  # still in static equilibrium after the refusals


def test_any_finite_multiple_of_dt_works_or_is_refused_cleanly(single: dict) -> None:
    """1e300 s is a multiple of dt: after it the raised force has always stood there (twice the static w);
    1.8e308 s has more samples than a double counts: fmi2Error with the reason, the instance unchanged."""
    result = run("huge_steps", fmu=single["fmu"], dt=COARSE.dt)
    assert result["after_huge"] == pytest.approx(2 * result["static"], rel=1e-9)
    assert result["overflow"] == 3  # fmi2Error
    assert any("exceeds the longest step" in line for line in result["_log"])
    assert result["after_refusal"] == result["after_huge"]
    assert result["after_step"] == pytest.approx(result["after_huge"], rel=1e-12)


def test_state_save_restore_serialize_and_reset(single: dict) -> None:
    result = run("states", fmu=single["fmu"], dt=COARSE.dt, steps=60)
    assert result["again"] == result["first"]  # bit-identical after restore
    assert result["other"] == result["first"]  # deserialized into a new instance
    assert result["after_reset"] == result["fresh"]
    assert result["state_bytes"] > 16 * COARSE.n_lags  # the full history, not just the inputs


def test_two_instances_are_independent(single: dict) -> None:
    result = run("two_instances", fmu=single["fmu"], dt=COARSE.dt, steps=80)
    assert result["together"] == result["alone"]


def test_long_run_keeps_memory_flat(single: dict) -> None:
    result = run("long_run", fmu=single["fmu"], h=10 * COARSE.dt, seconds=5.0)
    rss = list(result["rss_mb"].values())
    assert rss[-1] - rss[0] < 5.0, result["rss_mb"]
    assert np.isfinite(result["w_end"]) and 4e-9 < result["w_end"] < 7e-9


def test_long_communication_step_advances_the_contact(single: dict) -> None:
    """A 1 ms step (10 samples) at 40 m/s stays within 1 % of the one-sample run."""
    track, dt, n = paper_track(), COARSE.dt, 2001
    _, path = _sliding(n, dt, -3 * track.d, SPEED, None)
    fine = run("drive", fmu=single["fmu"], inputs={"F[1]": [1.0] * n, "x[1]": path.tolist()}, h=dt,
               outputs=["w[1]"])
    coarse = run("drive", fmu=single["fmu"], inputs={"F[1]": [1.0] * 201, "x[1]": path[::10].tolist()}, h=10 * dt,
                 outputs=["w[1]"])
    w_fine, w_coarse = np.array(fine["outputs"][0])[::10], np.array(coarse["outputs"][0])
    assert np.max(np.abs(w_coarse - w_fine)) < 0.01 * np.max(np.abs(w_fine))


def test_default_runtime_is_native_with_a_python_fallback(monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(build.shutil, "which", lambda name: "/usr/bin/cc")
    assert build.resolved_runtime(None) == "native"
    monkeypatch.setattr(build.shutil, "which", lambda name: None)
    assert build.resolved_runtime(None) == "python"
    assert "no C compiler" in capsys.readouterr().err
    assert build.resolved_runtime("native") == "native"  # asked for: the compile step will say why it fails
    with pytest.raises(ValueError, match="--runtime"):
        build.resolved_runtime("java")


def test_python_runtime_builds_after_one_ran_in_the_process(single: dict, cache: Path, tmp_path: Path) -> None:
    """A Python-runtime FMU opened in a process puts its bundled copy of pythonfmu (no builder binaries) on sys.path;
    a Python-runtime build after it in that process must still use the installed pythonfmu. A fresh interpreter,
    so that nothing imported pythonfmu before the FMU did (as in a test worker whose first test ran such an FMU)."""
    if single["runtime"] != "python":
        pytest.skip("the Python runtime's builder")
    script = f"""
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from railgreen.build import build_railtrack_fmu
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
fmu = {str(single["fmu"])!r}
description = read_model_description(fmu)
slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(fmu, {str(tmp_path / "unzipped")!r}),
                  modelIdentifier=description.coSimulation.modelIdentifier, instanceName="first")
slave.instantiate()
import pythonfmu
print("pythonfmu imported from", pythonfmu.__file__)
built = build_railtrack_fmu(contacts=1, out=Path({str(tmp_path / "second.fmu")!r}), runtime="python", progress=False,
                            settings=KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ), cache_dir=Path({str(cache)!r}))
print("problems", built["problems"])
slave.terminate()
slave.freeInstance()
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert str(tmp_path / "unzipped") in done.stdout  # the hazard was there: pythonfmu came from the FMU's copy
    assert "problems []" in done.stdout and (tmp_path / "second.fmu").is_file()
