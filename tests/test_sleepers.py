"""Sleeper outputs of the RailTrack FMU (Q_pad, Q_ballast, z_sleeper at chosen sleepers): the statics they must
satisfy, both runtimes alike (outputs and states), FMI 3.0 as FMI 2.0, and the CLI's check of the positions; those of
the RailContact FMU over a defective track, both runtimes alike (outputs and states)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from fmu_runner import run

from railgreen.build import RUNTIMES, build_contact_fmu, build_railtrack_fmu
from railgreen.cli import main
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import SLEEPER_QUANTITIES, GreenKernel, KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.railtrack import RailTrackModel
from railgreen.receptance import static_receptance
from railgreen.track import TrackParameters, default_track_path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / ".cache" / "kernels"
COARSE = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ)
EQUAL = 1e-12  # relative to each output's largest value: the runtimes differ only in summation order (test_native.py)
LOAD = 1e5  # N
STEPS = 40


def sleepers_at(track: TrackParameters, first: int, last: int) -> tuple[float, ...]:
    """The sleepers k = first .. last, at (k + 1/2) d (m)."""
    return tuple((k + 0.5) * track.d for k in range(first, last + 1))


def sleeper_outputs(sleepers: int) -> list[str]:
    """The FMI 2.0 names of the sleeper outputs, in the model's order."""
    return [f"{quantity}[{k + 1}]" for quantity in SLEEPER_QUANTITIES for k in range(sleepers)]


@pytest.fixture(scope="module")
def kernels(track: TrackParameters) -> dict[str, GreenKernel]:
    """The coarse kernels of w and of each sleeper quantity (cached: ~30 s the first time, then read)."""
    quantities = ("w", *SLEEPER_QUANTITIES)
    return {q: cached_kernel(track, dataclasses.replace(COARSE, quantity=q), CACHE)[0] for q in quantities}


def test_a_standing_load_is_carried_by_the_sleepers(track: TrackParameters, kernels: dict[str, GreenKernel]) -> None:
    """100 kN standing at x = 0 in static equilibrium over the sleepers k = -8..7: each sleeper's rail-seat force is
    the exact static one, the rail-seat forces add up to the load, the ballast carries the same, z_s = Q_ballast / k_bz.

    Error model: each tabulated static value is off by at most the kernel's static error (metadata: the largest
    error of the static sum at sampled pairs, over the largest static value, the quantity under a load at x = 0
    read at x = 0) times that peak; the sleepers' errors may add coherently, so the sum's by at most n times that.
    The exact static solution puts the rest of the load (here -6.9e-5 of it, an uplift) on the sleepers beyond
    k = -8..7, at 5.9 m and farther, which the 6 m kernel range does not reach: that part is taken from the exact
    solution (static_receptance), not from the kernel."""
    sleepers = sleepers_at(track, -8, 7)
    n = len(sleepers)
    model = RailTrackModel(kernels["w"], 1, sleepers=sleepers,
                           sleeper_kernels=tuple(kernels[q] for q in SLEEPER_QUANTITIES))
    model.set_real("F", 0, LOAD)
    q_pad, q_ballast, z_sleeper = model.outputs()[1:].reshape(3, n)
    series = track.k_rz * track.k_bz / (track.k_rz + track.k_bz)  # N/m: pad and ballast in series, statically
    exact_pad = series * LOAD * static_receptance(track, np.array(sleepers), np.array([0.0]))[:, 0]
    peak = series * LOAD * static_receptance(track, 0.0, 0.0)[0, 0]  # N: Q_pad's and Q_ballast's; z_sleeper's / k_bz
    error = {q: kernels[q].metadata["accuracy"]["static_error_over_static_peak"] for q in SLEEPER_QUANTITIES}
    left_out = abs(np.sum(exact_pad) - LOAD)  # the exact load on the sleepers beyond these
    assert np.max(np.abs(q_pad - exact_pad)) <= error["Q_pad"] * peak
    assert abs(np.sum(q_pad) - LOAD) <= n * error["Q_pad"] * peak + left_out
    assert abs(np.sum(q_ballast) - LOAD) <= n * error["Q_ballast"] * peak + left_out
    allowed = (error["z_sleeper"] + error["Q_ballast"]) * peak
    assert np.max(np.abs(z_sleeper * track.k_bz - q_ballast)) <= allowed


@pytest.fixture(scope="module")
def fmus(track: TrackParameters, kernels: dict[str, GreenKernel], tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Two contacts, an observer and five sleepers (k = -4..0, around the moving loads): FMI 2.0 in both runtimes,
    FMI 3.0 native."""
    tmp = tmp_path_factory.mktemp("sleepers")
    builds = {"python": ("python", 2), "native": ("native", 2), "fmi3": ("native", 3)}
    return {name: build_railtrack_fmu(contacts=2, observers=(0.0,), sleepers=sleepers_at(track, -4, 0),
                                      out=tmp / name / "RailTrack.fmu", settings=COARSE, cache_dir=CACHE,
                                      progress=False, runtime=runtime, fmi=fmi)
            for name, (runtime, fmi) in builds.items()}


def test_both_runtimes_give_the_same_sleeper_outputs_and_swap_states(fmus: dict) -> None:
    """The moving two-contact run (fmu_runner.moving_steps), its sleeper outputs, and a state serialized by either
    runtime continued by the other."""
    assert all(summary["problems"] == [] for summary in fmus.values())
    assert_runtimes_agree_and_swap_states(fmus, ["w[1]", "w_pred[1]", *sleeper_outputs(5)])


def assert_runtimes_agree_and_swap_states(fmus: dict, outputs: list[str]) -> None:
    """The outputs of the moving two-contact run (fmu_runner.moving_steps) after a state is saved: the Python and the
    native FMU's (fmus["python"], fmus["native"]) alike to EQUAL of each output's largest, and each runtime's state
    continued by the other gives them again."""
    saved = {runtime: run("serialized_state", fmu=fmus[runtime]["fmu"], dt=COARSE.dt, steps=STEPS, outputs=outputs)
             for runtime in ("python", "native")}
    after = {runtime: np.array(saved[runtime]["after"]).reshape(STEPS, -1) for runtime in saved}
    scale = np.max(np.abs(after["python"]), axis=0)
    assert np.all(scale > 0) and np.all(np.max(np.abs(after["native"] - after["python"]), axis=0) <= EQUAL * scale)
    assert len(saved["python"]["state"]) == len(saved["native"]["state"])
    for source, target in (("python", "native"), ("native", "python")):
        continued = run("continue_from", fmu=fmus[target]["fmu"], state=saved[source]["state"], dt=COARSE.dt,
                        k0=STEPS, steps=STEPS, outputs=outputs)
        got = np.array(continued["after"]).reshape(STEPS, -1)
        assert np.all(np.max(np.abs(got - after[source]), axis=0) <= EQUAL * scale), (source, target)


def test_fmi3_sleeper_arrays_give_the_fmi2_values(fmus: dict) -> None:
    """FMI 3.0 arrays Q_pad, Q_ballast, z_sleeper sized by n_sleepers: the FMI 2.0 FMU's values (one C model behind
    both layers), and its states round trip."""
    arrays = ("w", "w_obs", *SLEEPER_QUANTITIES)
    three = run("fmi3_drive", fmu=fmus["fmi3"]["fmu"], dt=COARSE.dt, steps=STEPS, arrays=arrays, values=3 + 15)
    two = np.array(run("two_contacts", fmu=fmus["native"]["fmu"], dt=COARSE.dt, steps=STEPS,
                       outputs=["w[1]", "w[2]", "w_obs[1]", *sleeper_outputs(5)])["outputs"])
    assert np.max(np.abs(np.array(three["outputs"]) - two)) <= EQUAL * np.max(np.abs(two))
    assert three["again_equal"] and three["other_equal"]


def test_a_position_that_is_no_sleepers_is_refused(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_status:
        main(["build", "railtrack", "--dt", "1e-4", "--cache-dir", str(CACHE), "--sleepers", "0.349,0.3",
              "--out", str(tmp_path / "RailTrack.fmu")])
    assert exit_status.value.code == 2
    message = capsys.readouterr().err
    assert "sleeper position 0.3 m is no sleeper's" in message and "the nearest are at -0.349 m and 0.349 m" in message
    assert not (tmp_path / "RailTrack.fmu").exists()


# ---- RailContact: the sleeper outputs of a defective track ------------------------------------------------------
#: a sleeper on half its ballast and one hanging 1 mm above it (sleepers k = 1 and 2), both passed by the contacts
DEFECTS = """
[[defect]]
sleeper = "1.047 m"
ballast_factor = 0.5

[[defect]]
sleeper = "1.745 m"
gap = "1 mm"
"""
CONTACT_STEP = 1e-3  # s: 10 kernel samples
CONTACT_STEPS = 100  # the first contact from 0 to 4 m at 40 m/s: over both defects
CONTACT_OUTPUTS = ["F[1]", "F[2]", "w[1]", "w[2]", *sleeper_outputs(4)]  # sleepers k = 0..3


def defective_track_file(folder: Path) -> Path:
    """The paper's track file with the DEFECTS tables, in folder."""
    path = folder / "defective.toml"
    path.write_text(default_track_path().read_text(encoding="utf-8") + DEFECTS, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def contact_fmus(track: TrackParameters, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """RailContact (wheel contract) with two contacts on the defective track, sleeper outputs at k = 0..3 (the
    defective sleepers among them): runtime -> FMU."""
    tmp = tmp_path_factory.mktemp("contact_sleepers")
    built = {runtime: build_contact_fmu(contract="wheel", track_file=defective_track_file(tmp), contacts=2,
                                        sleepers=sleepers_at(track, 0, 3), out=tmp / f"{runtime}.fmu",
                                        settings=COARSE, cache_dir=CACHE, progress=False, runtime=runtime)
             for runtime in RUNTIMES}
    assert all(summary["problems"] == [] for summary in built.values())
    return {runtime: summary["fmu"] for runtime, summary in built.items()}


@pytest.fixture(scope="module")
def moving_contacts(contact_fmus: dict[str, str]) -> dict[str, np.ndarray]:
    """runtime -> CONTACT_OUTPUTS after each of CONTACT_STEPS steps, the contacts at 40 m/s from x = 0 and -2.5 m."""
    return {runtime: np.array(run("profile_run", module="contact_runner", fmu=fmu, h=CONTACT_STEP,
                                  steps=CONTACT_STEPS, contacts=2, outputs=CONTACT_OUTPUTS)["outputs"])
            for runtime, fmu in contact_fmus.items()}


def test_railcontact_runtimes_give_the_same_sleeper_outputs_over_the_defects(moving_contacts: dict) -> None:
    """Every output of the native runtime within EQUAL of its peak of the Python runtime's, the defective sleepers'
    (their own chains) and the intact ones' (the kernels, the defects' forces among the sources) alike. The hanging
    sleeper's ballast force is 0 while it hangs and positive once it has landed: the run passes both ballast states."""
    python, native = moving_contacts["python"], moving_contacts["native"]
    peak = np.max(np.abs(python), axis=0)
    assert np.all(peak > 0)
    assert np.all(np.max(np.abs(native - python), axis=0) <= EQUAL * peak)
    hanging = python[:, CONTACT_OUTPUTS.index("Q_ballast[3]")]
    assert np.any(hanging == 0) and np.any(hanging > 0)


def test_railcontact_states_with_sleepers_and_defects_swap_between_the_runtimes(contact_fmus: dict,
                                                                                moving_contacts: dict) -> None:
    """A state saved by either runtime as the first contact nears the hanging sleeper (from x = 1.3 m) continues in
    a fresh instance of the other (its own history the start's at x = 0): 4 steps on, the outputs are the saver's,
    within EQUAL of the moving run's peaks (the same loads over the same sleepers: the same scale)."""
    result = run("profile_states", module="contact_runner", python=contact_fmus["python"],
                 native=contact_fmus["native"], h=CONTACT_STEP, contacts=2, outputs=CONTACT_OUTPUTS, start={}, x0=1.3)
    peak = np.max(np.abs(moving_contacts["python"]), axis=0)
    for saver, restorer in (("python", "native"), ("native", "python")):
        continued = np.array(result[f"{restorer}_from_{saver}"])
        assert np.all(np.abs(continued - np.array(result[f"{saver}_saver"])) <= EQUAL * peak), (saver, restorer)
