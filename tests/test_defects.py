"""Local defects of the sleepers (railgreen.defects, [[defect]] tables): the track file's tables and their errors, the
correction's limits (an intact defect changes nothing; a gap larger than any motion is a missing ballast; a gap of 0
is the intact sleeper while its ballast stays in compression), and the RailContact FMU's two runtimes with defects.
The accuracy against the FE model of the same defective track: benchmarks/bench_defects.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from railgreen.build import build_contact_fmu, support_rows
from railgreen.contact import ContactParameters, ContactRail
from railgreen.contact_model import defects_of
from railgreen.cosim import message_callbacks
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.track import Defect, TrackParameterError, default_track_path, read_defects

ROOT = Path(__file__).resolve().parents[1]
COARSE = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ)
SPEED = 40.0  # m/s


def track_file(tmp_path: Path, tables: str) -> Path:
    path = tmp_path / "defective.toml"
    path.write_text(default_track_path().read_text() + "\n" + tables)
    return path


def test_defect_tables_are_read_with_their_units(tmp_path: Path, track) -> None:
    tables = '[[defect]]\nsleeper = "0.349 m"\ngap = "1 mm"\n\n[[defect]]\nsleeper = -1.047\nballast_factor = 0\n'
    defects = read_defects(track_file(tmp_path, tables), track.d)
    assert defects == (Defect(0.349, gap=1e-3), Defect(-1.047, ballast_factor=0.0))


@pytest.mark.parametrize("table, message", [
    ('sleeper = "0.3 m"', "nearest are at -0.349 m and 0.349 m"), ("gap = 0.001", "missing sleeper"),
    ('sleeper = "0.349 m"\ngap = "-1 mm"', "gap = -0.001 must be >= 0"),
    ('sleeper = "0.349 m"\npad_factor = 0', "pad_factor = 0 must be > 0"),
    ('sleeper = "0.349 m"\nstiffness = 1', "unknown key"), ('sleeper = "0.349 m"\ngap = "1 kg"', "gap")])
def test_bad_defect_tables_are_refused_naming_the_defect(tmp_path: Path, track, table: str, message: str) -> None:
    with pytest.raises(TrackParameterError, match=f"defect 1: .*{message}"):
        read_defects(track_file(tmp_path, f"[[defect]]\n{table}\n"), track.d)


def test_the_railtrack_fmu_refuses_a_track_with_defects(tmp_path: Path) -> None:
    from railgreen.build import build_railtrack_fmu
    with pytest.raises(ValueError, match=r"\[\[defect\]\] tables, which the RailTrack FMU does not carry"):
        build_railtrack_fmu(track_file=track_file(tmp_path, '[[defect]]\nsleeper = "0.349 m"\n'), out=tmp_path / "r.fmu",
                            settings=COARSE, cache_dir=ROOT / ".cache" / "kernels", progress=False)


def test_a_sleeper_named_twice_is_refused(tmp_path: Path, track) -> None:
    tables = '[[defect]]\nsleeper = "0.349 m"\n[[defect]]\nsleeper = 0.349\ngap = 0.0\n'
    with pytest.raises(TrackParameterError, match="defect 2: the sleeper at 0.349 m has a defect already"):
        read_defects(track_file(tmp_path, tables), track.d)


START = -6.3  # m: the wheel starts beyond the kernel's reach of the defects (the start is then in equilibrium)


def _run(kernel, track, defects: tuple[Defect, ...], steps: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """A suspension half wheel moving at 40 m/s from START to 1.7 m over the defects (at the kernel dt): its F (N),
    and the intact chain's ballast force at the first defect (N, positive pressing the ballast; 0 without defects)."""
    rail = ContactRail(kernel, "suspension", 1, ContactParameters(), defects=defects_of(support_rows(track, defects)))
    inputs = {"za": np.zeros(1), "vza": np.zeros(1), "x": np.array([START]), "v": np.array([SPEED]),
              "r_wheel": np.zeros(1)}
    rail.start(inputs)
    forces, ballast = [], []
    for k in range(steps):
        inputs["x"] = np.array([START + SPEED * k * kernel.dt])
        rail.step(inputs, 1)
        forces.append(rail.state.force[0])
        intact = rail.defects.intact[0] if rail.defects else None
        ballast.append(intact.ballast_force(*intact.state[:2], True) if intact else 0.0)
    return np.array(forces), np.array(ballast)


@pytest.fixture(scope="module")
def kernel(track):
    return cached_kernel(track, COARSE, ROOT / ".cache" / "kernels", progress=False)[0]


def test_the_correction_meets_its_limits(kernel, track) -> None:
    """An intact 'defect' changes the force only by rounding (its force difference is exactly 0: the two chains are
    one); a gap larger than any motion is ballast_factor = 0 bit for bit (the ballast never touches); a gap of 0 is
    the intact sleeper, bit for bit, while the intact sleeper's ballast is in compression, and departs from it once
    that ballast would pull (the rail's uplift ahead of the wheel lifts the sleeper)."""
    x = 0.5 * track.d
    intact, _ = _run(kernel, track, ())
    same, _ = _run(kernel, track, (Defect(x),))
    assert np.abs(same - intact).max() <= 1e-12 * intact.max()
    far_gap, _ = _run(kernel, track, (Defect(x, gap=1.0),))
    no_ballast, _ = _run(kernel, track, (Defect(x, ballast_factor=0.0),))
    np.testing.assert_array_equal(far_gap, no_ballast)
    assert np.abs(no_ballast - intact).max() > 0.005 * intact.max()  # the missing ballast is felt
    zero_gap, ballast = _run(kernel, track, (Defect(x, gap=0.0),))
    pulling = np.flatnonzero(ballast < 0)
    assert pulling.size, "the case must lift the sleeper to test the unilateral ballast"
    np.testing.assert_array_equal(zero_gap[: pulling[0]], same[: pulling[0]])
    assert np.abs(zero_gap - same)[pulling[0]:].max() > 1e-6 * intact.max()


def _initialization_messages(fmu: str, reals: dict[str, float], flags: dict[str, bool]) -> tuple[str, bool]:
    """What the FMU logs when initialization ends with these start values (logging off: errors and warnings are
    still reported), and whether it refused (fmi2Error)."""
    description, messages = read_model_description(fmu), []
    refs = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(fmu), instanceName="rail",
                      modelIdentifier=description.coSimulation.modelIdentifier)
    slave.instantiate(callbacks=message_callbacks(messages))
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([refs[name] for name in reals], list(reals.values()))
    slave.setBoolean([refs[name] for name in flags], list(flags.values()))
    try:
        slave.exitInitializationMode()
        refused = False
    except FMICallException:
        refused = True
    slave.freeInstance()
    return " ".join(messages), refused


def test_both_runtimes_carry_the_defects_alike(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Native and Python RailContact over a half-stiff and a hanging sleeper: the same forces to 1e-12 of the peak
    (the runtimes' agreement elsewhere, tests/test_contact.py; the native runtime sums the defects' standing sources
    from tables of their own, in another order); the native loops compiled for AVX2 and SSE2 give the same bits;
    without cross coupling both refuse to start, saying why; a start that loads a defective sleeper (not in
    equilibrium: the streams start without the defects' forces) is warned of in the same words, one beyond the
    influence range is not."""
    track = track_file(tmp_path, '[[defect]]\nsleeper = "-0.349 m"\nballast_factor = 0.5\n'
                                 '[[defect]]\nsleeper = "0.349 m"\ngap = "1 mm"\n')
    t = np.arange(0.0, 0.1201, 2e-4)
    signal = np.array(list(zip(t, -3.0 + SPEED * t, -5.5 + SPEED * t)),
                      dtype=[("time", float), ("x[1]", float), ("x[2]", float)])
    forces, warnings = {}, {}
    for runtime in ("native", "python"):
        fmu = build_contact_fmu(contract="suspension", contacts=2, out=tmp_path / f"{runtime}.fmu", settings=COARSE,
                                runtime=runtime, progress=False, initial_positions=(-3.0, -5.5), track_file=track,
                                cache_dir=ROOT / ".cache" / "kernels")["fmu"]
        result = simulate_fmu(fmu, stop_time=0.12, step_size=2e-4, output=["F[1]", "F[2]"], input=signal,
                              start_values={"v[1]": SPEED, "v[2]": SPEED})
        forces[runtime] = np.column_stack([result["F[1]"], result["F[2]"]])
        refusal, refused = _initialization_messages(fmu, {}, {"cross_coupling": False})
        assert refused and "defects need cross_coupling" in refusal  # with logging off too
        near, refused = _initialization_messages(fmu, {"x[1]": 0.0, "x[2]": -2.5}, {})
        far, _ = _initialization_messages(fmu, {"x[1]": -7.0, "x[2]": -9.5}, {})
        assert not refused and "is loaded at the start" not in far
        warnings[runtime] = near[near.index("the defective sleeper"):]
    assert forces["python"].max() > 1.05 * ContactParameters().static_force  # the defects are felt
    assert warnings["native"] == warnings["python"] and "the defective sleeper at 0.349 m" in warnings["native"]
    np.testing.assert_allclose(forces["native"], forces["python"], atol=1e-12 * forces["python"].max())
    if "avx2" in Path("/proc/cpuinfo").read_text():  # (the kernel is loaded anew, and its loops chosen, per run)
        monkeypatch.setenv("RAILGREEN_SIMD", "sse2")
        result = simulate_fmu(tmp_path / "native.fmu", stop_time=0.12, step_size=2e-4, output=["F[1]", "F[2]"],
                              input=signal, start_values={"v[1]": SPEED, "v[2]": SPEED})
        assert np.array_equal(np.column_stack([result["F[1]"], result["F[2]"]]), forces["native"])
