"""Studies: a bad study file is refused before any run, naming the key; a small study runs on a Dask LocalCluster
(started and stopped by the test) with one failing run recorded while the other goes on; its figures equal those of
the same co-simulation run by hand (examples/vehicle_coupling.py's fmpy loop); an interrupted study resumes, reading
back the finished runs instead of running them again."""

from __future__ import annotations

import json
import os
import runpy
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from railgreen.answers import run_answers
from railgreen.cli import main
from railgreen.study import StudyFileError, load_study
from railgreen.study_runner import run_study
from railgreen.vehicles import CONTRACT_MODELS

ROOT = Path(__file__).resolve().parents[1]
# the coarse kernel other tests use too (tests/test_fmu.py COARSE): 0.1 ms, the paper's band; cached in .cache/kernels
COARSE_TRACK = '[track]\ndt = "0.1 ms"\nf_max = "2200 Hz"\n'
DIP = '[excitation]\nkind = "dip"\ndepth = "0.5 mm"\nlength = "0.4 m"\nat = "1.5 m"\n'


def study_file(folder: Path, body: str, name: str = "study.toml", track: str = "") -> Path:
    """A study file of the coarse kernel (``track``: more of its [track] table) and the suspension contract."""
    path = folder / name
    path.write_text(f'[study]\nname = "test"\n{COARSE_TRACK}{track}[vehicle]\ncontract = "suspension"\n{body}')
    return path


@pytest.mark.parametrize("body, message", [
    ("[sweeps]\nspeed = [1]\n", "[sweeps]: unknown table"),
    ("[run]\nstep = \"1 ms\"\nstepsize = 2\n", "run.stepsize: unknown key"),
    ("[run]\nstep = \"1 kg\"\n", "run.step: quantity '1 kg' has unit kg, expected s"),
    ("[run]\nstep = \"0.15 ms\"\n", "run.step: must be a whole multiple of the kernel's dt"),
    ("[sweep]\nspeeed = [\"40 m/s\"]\n", "sweep.speeed: unknown quantity 'speeed'"),
    ("[sweep]\nspeed = []\n", "sweep.speed: must be a non-empty list"),
    (DIP + "[sweep]\n\"excitation.height\" = [\"1 mm\"]\n", "the 'dip' excitation has no parameter 'height'"),
    ("[draws]\ncount = 3\n[draws.vary]\nspeed = {gauss = [1, 2]}\n", "draws.vary.speed: must be {uniform"),
    ("[excitation]\nkind = \"crack\"\n", "excitation.kind: must be one of"),
    (DIP.replace("0.5 mm", "-0.5 mm"), "depth"),
])
def test_a_bad_study_file_is_refused_naming_the_key(tmp_path: Path, body: str, message: str) -> None:
    path = study_file(tmp_path, body)
    with pytest.raises(StudyFileError) as refused:
        run_study(load_study(path), tmp_path / "out", progress=False)
    assert message in str(refused.value) and str(path) in str(refused.value)
    assert not list((tmp_path / "out").glob("runs/*.json"))  # refused before any run


def test_the_command_refuses_a_bad_study_in_one_line(tmp_path: Path, capsys) -> None:
    path = study_file(tmp_path, "[sweep]\nspeeed = [40]\n")
    with pytest.raises(SystemExit) as exit_:
        main(["study", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "sweep.speeed: unknown quantity" in err


def test_a_study_on_a_local_cluster_matches_the_hand_run_and_records_a_failing_run(tmp_path: Path) -> None:
    """Two runs: the example half bogie over a dip at 40 m/s, and the same with a negative frame mass, which the
    vehicle FMU refuses: that run is a row with its error, the other has the numbers of examples/vehicle_coupling.py's
    own fmpy loop on the same FMUs, bit for bit."""
    path = study_file(tmp_path, DIP + '[run]\nstep = "1 ms"\nduration = "0.12 s"\n'
                                      '[sweep]\nframe_mass = ["1300 kg", "-1 kg"]\n')
    out = tmp_path / "out"
    counts = run_study(load_study(path), out, workers=2, progress=False)
    assert counts == {"runs": 2, "read back": 0, "run": 2, "failed": 1, "lost": 0}
    table = {row["frame_mass"]: row for row in (json.loads(p.read_text()) for p in (out / "runs").glob("*.json"))}
    failed, ok = table[-1.0], table[1300.0]
    assert failed["status"] == "failed" and "frame_mass = -1.0 must be positive" in failed["error"]
    assert ok["status"] == "ok" and ok["error"] == ""
    assert (out / "results.csv").read_text().count("\n") == 3 and (out / "results.parquet").exists()

    run_vehicle = runpy.run_path(str(ROOT / "examples" / "vehicle_coupling.py"))["run_vehicle"]
    rail = next((out / "fmus").glob("rail-*.fmu"))
    hand = run_vehicle(str(rail), str(out / "fmus" / "vehicles" / f"{CONTRACT_MODELS['suspension']}.fmu"),
                       "suspension", 1e-3, 120, vehicle_start={"speed": 40.0})
    force, w = np.array(hand["F"]), np.array(hand["w"])
    t = 1e-3 * np.arange(1, 121)
    first_impact = 1.5 / 40.0  # the joint (the dip's kink) is at x = 1.5 m; the leading wheel starts at x = 0
    by_hand = run_answers(t, force[:, 0], w[:, 0], 60000.0 + 600.0 * 9.81, defect_time=first_impact)
    assert ok["F_max_1"] == by_hand["F_max"] and ok["P2_1"] == by_hand["P2"] and ok["w_max_1"] == by_hand["w_max"]
    assert ok["F_max"] == float(np.max(force)) and ok["F_min"] == float(np.min(force))
    import xarray as xr

    with xr.open_dataset(out / "series" / f"{ok['run_id']}.nc", engine="scipy") as series:
        assert np.array_equal(series["F"].values, force) and np.array_equal(series["w"].values, w)


def test_an_interrupted_study_resumes_without_running_the_finished_runs_again(tmp_path: Path) -> None:
    """The command is interrupted (SIGINT, as Ctrl-C) once its first run is written; it exits 130 with the finished
    runs on disk and the tables written from them. Run again, it reads them back and runs only the rest."""
    path = study_file(tmp_path, DIP + '[run]\nstep = "1 ms"\nduration = "0.3 s"\nseries = false\n'
                                      '[sweep]\nspeed = ["20 m/s", "25 m/s", "30 m/s", "35 m/s", "40 m/s", "45 m/s"]\n')
    out = tmp_path / "out"
    child = subprocess.Popen([sys.executable, "-m", "railgreen", "study", str(path), "--out", str(out), "--workers", "1",
                              "--quiet", "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")) and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    finished = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert child.returncode == 130 and "run the same command again to resume" in err, err
    assert 1 <= len(finished) < 6
    assert (out / "results.csv").read_text().count("\n") == len(finished) + 1  # the tables of what is done
    counts = run_study(load_study(path), out, workers=1, progress=False)
    assert counts["read back"] == len(finished) and counts["run"] == 6 - len(finished) and counts["lost"] == 0
    assert all((out / "runs" / name).read_bytes() == data for name, data in finished.items())  # not rewritten
    assert (out / "results.csv").read_text().count("\n") == 7


def test_a_users_vehicle_fmu_with_a_connection_table_and_the_monolithic_reference(tmp_path: Path) -> None:
    """On a running cluster (a scheduler's address): the example vehicle given as a user's FMU file (vehicle.fmu,
    its names by the connection table) gives the example's numbers; run.reference adds the monolithic solution's error (railgreen.coupled), which at a
    1 ms step is the suspension contract's documented accuracy (0.18 % at 1 ms, docs/coupling.md; bound 0.5 %)."""
    from railgreen.vehicles import build_vehicle_fmus

    from dask.distributed import LocalCluster

    vehicle = build_vehicle_fmus(tmp_path / "vehicles")[CONTRACT_MODELS["suspension"]]
    common = DIP + '[run]\nstep = "1 ms"\nduration = "0.1 s"\nseries = false\n'
    users = study_file(tmp_path, f'fmu = "{vehicle}"\n[vehicle.connections]\nza = "za[{{i}}]"\n' + common, "users.toml")
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:  # as --scheduler ADDRESS
        example = run_study(load_study(study_file(tmp_path, common + "reference = true\n", "example.toml")),
                            tmp_path / "example", scheduler=cluster.scheduler_address, progress=False)
        assert run_study(load_study(users), tmp_path / "users", scheduler=cluster.scheduler_address,
                         progress=False)["failed"] == example["failed"] == 0
    a, b = (json.loads(next((tmp_path / o / "runs").glob("*.json")).read_text()) for o in ("example", "users"))
    assert a["F_max"] == b["F_max"] and a["P2"] == b["P2"]
    assert 0 < a["error_reference"] < 5e-3 and a["F_max_reference"] > 65886.0

    bad = study_file(tmp_path, f'fmu = "{vehicle}"\n[vehicle.connections]\nza = "za_{{i}}"\n' + common, "bad.toml")
    with pytest.raises(StudyFileError, match=r"vehicle.connections.za: HalfBogieFrame.fmu has no variable 'za_1'"):
        load_study(bad)
    with pytest.raises(StudyFileError, match=r"run.reference: the monolithic reference is the example half bogie's"):
        load_study(study_file(tmp_path, f'fmu = "{vehicle}"\n' + common + "reference = true\n", "ref.toml"))


def test_a_train_is_a_half_bogie_per_bogie_on_one_rail(tmp_path: Path) -> None:
    """[vehicle] cars = 4: eight half bogies, 16 contacts, their leading wheels where train_positions puts them."""
    from railgreen.contact import train_positions

    study = load_study(study_file(tmp_path, 'cars = 4\n'))
    assert study.contacts() == 16 and study.x0 == train_positions(4)[::2]
    with pytest.raises(StudyFileError, match="vehicle.cars: give either x0 or cars"):
        load_study(study_file(tmp_path, 'cars = 4\nx0 = "0 m"\n', "both.toml"))


def test_a_kept_rail_fmu_is_reused_only_for_the_same_contract_and_kernel(tmp_path: Path) -> None:
    """OUT/fmus/rail-<key>.fmu: the key changes with the contract, the kernel and the sleeper outputs, not only with
    the excitation."""
    from railgreen.study_excitation import run_profiles
    from railgreen.study_runner import RailFmu
    from railgreen.track import default_track_path

    def key(body: str, name: str, track: str = "") -> str:
        study = load_study(study_file(tmp_path, DIP + body, name, track))
        run = study.runs()[0]
        return RailFmu(run_profiles(study, [run])[run.run_id], Path(str(run.values["track"])), study).key

    base = key("", "a.toml")
    assert key("", "b.toml") == base
    assert key('[run]\nstep = "0.2 ms"\n', "c.toml") == base  # the step is the master's, not the FMU's
    assert key("", "s.toml", 'sleepers = ["0.349 m"]\n') != base  # the sleeper outputs are the FMU's
    (tmp_path / "hanging.toml").write_text(default_track_path().read_text() + HANGING_1MM)
    assert key("", "t.toml", 'file = "hanging.toml"\n') != base  # so are the track file's defects
    with_kernel = study_file(tmp_path, DIP, "d.toml")
    with_kernel.write_text(with_kernel.read_text().replace('f_max = "2200 Hz"', 'f_max = "3000 Hz"'))
    study = load_study(with_kernel)
    run = study.runs()[0]
    assert RailFmu(run_profiles(study, [run])[run.run_id], Path(str(run.values["track"])), study).key != base
    wheel = study_file(tmp_path, DIP, "e.toml")
    wheel.write_text(wheel.read_text().replace('contract = "suspension"', 'contract = "wheel"'))
    study = load_study(wheel)
    run = study.runs()[0]
    assert RailFmu(run_profiles(study, [run])[run.run_id], Path(str(run.values["track"])), study).key != base



def test_run_ids_follow_the_content_of_the_files_a_run_reads(tmp_path: Path) -> None:
    """A resumed study must not read back a run whose track file (or excitation file) has changed since: the ids hash
    the files' content, so an edited file runs again and an unchanged one (anywhere on disk) does not."""
    from railgreen.track import default_track_path

    track = tmp_path / "track.toml"
    track.write_text(default_track_path().read_text())
    study = study_file(tmp_path, DIP + '[sweep]\nspeed = ["30 m/s", "40 m/s"]\n', track='file = "track.toml"\n')
    ids = [run.run_id for run in load_study(study).runs()]
    assert len(set(ids)) == 2 and [run.run_id for run in load_study(study).runs()] == ids
    track.write_text(default_track_path().read_text() + HANGING_1MM)
    edited = [run.run_id for run in load_study(study).runs()]
    assert not set(edited) & set(ids)
    track.write_text(default_track_path().read_text())
    assert [run.run_id for run in load_study(study).runs()] == ids


HANGING_1MM = '\n[[defect]]\nsleeper = "0.349 m"\ngap = "1 mm"\n'  # the sleeper at d/2 hangs 1 mm over its ballast
SLEEPERS = 'sleepers = ["-0.349 m", "0.349 m", "1.047 m"]\n'  # the hanging sleeper's neighbours either side, and it


def test_sleeper_positions_are_checked_against_the_tracks_sleepers(tmp_path: Path) -> None:
    with pytest.raises(StudyFileError, match=r"track.sleepers: sleeper position 0.3 m is no sleeper's: sleepers "
                                             r"stand at \(k \+ 1/2\) d \(d = 0.698 m\); the nearest are at "
                                             r"-0.349 m and 0.349 m"):
        load_study(study_file(tmp_path, "", track='sleepers = ["0.3 m"]\n'))


def test_a_hanging_sleeper_unloads_its_ballast_onto_its_neighbours(tmp_path: Path) -> None:
    """The example half bogie at 40 m/s over the intact track and over one with the sleeper at d/2 hanging 1 mm, the
    sleepers either side recorded: every per-sleeper answer is there and finite; the hanging sleeper's peak ballast
    force is below the intact one's, its neighbours' above (they carry what it does not). The margins are tens of kN
    against kernel errors of ~1e-3 of the peak (docs/fmu-reference.md, sleeper outputs), so the signs are robust."""
    from railgreen.track import default_track_path
    import xarray as xr

    (tmp_path / "hanging.toml").write_text(default_track_path().read_text() + HANGING_1MM)
    path = study_file(tmp_path, 'x0 = "-1 m"\n[run]\nstep = "0.1 ms"\nduration = "0.07 s"\nsettle = "2 ms"\n'
                                '[sweep]\ntrack = ["paper", "hanging.toml"]\n', track=SLEEPERS)
    out = tmp_path / "out"
    # a process of its own: an earlier test's hand run instantiates pythonfmu FMUs in this one, which puts their
    # resources (an embedded pythonfmu without its binaries) on sys.path, inherited by a LocalCluster's workers, whose
    # Python-runtime builds (a rail with sleepers) would then pack no binaries
    done = subprocess.run([sys.executable, "-m", "railgreen", "study", str(path), "--out", str(out), "--workers", "2",
                           "--quiet", "--no-plots"], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert done.returncode == 0 and "(0 failed)" in done.stdout, done.stdout + done.stderr
    rows = {Path(r["track"]).name: r for r in (json.loads(p.read_text()) for p in (out / "runs").glob("*.json"))}
    intact, hanging = rows["paper.toml"], rows["hanging.toml"]
    names = [f"{q}_max_{k}" for q in ("Q_pad", "Q_ballast", "z_sleeper") for k in (1, 2, 3)]
    assert all(np.isfinite(row[name]) for row in (intact, hanging) for name in names)
    assert hanging["Q_ballast_max_2"] < intact["Q_ballast_max_2"]
    assert all(hanging[f"Q_ballast_max_{k}"] > intact[f"Q_ballast_max_{k}"] for k in (1, 3))  # the neighbours
    assert hanging["z_sleeper_max_2"] > 1e-3  # it landed: moved down by more than the gap
    with xr.open_dataset(out / "series" / f"{hanging['run_id']}.nc", engine="scipy") as series:
        assert series["Q_ballast"].shape == (700, 3) and list(series["x_sleeper"].values) == [-0.349, 0.349, 1.047]
        assert float(series["Q_ballast"].max("time")[1]) == hanging["Q_ballast_max_2"]  # settle: the peak is later
