"""Local defects against the independent FE model of the same defective track, and what they cost.

    python benchmarks/bench_defects.py              # about 6 min (the sleeper kernels build once, ~45 s each)

Accuracy: a 100 kN load, ramped over 20 ms from rest, moving at 40 m/s from x = -2 m over defective sleepers, the
kernel's correction (railgreen.defects: each defective sleeper's force difference solved at every sample, on the
periodic track's kernel; the neighbours' ballast forces from the Q_ballast kernel) against railgreen.fe_newmark
(the defective supports assembled into the FE model, a hanging sleeper's unilateral ballast solved with the loads;
64 elements a span, Newmark at the same dt). Cases: linear defects (a sleeper on half its ballast, one on half its
pad), a sleeper hanging 1 mm and 3 mm. Errors: largest difference over the run, of the FE peak, for the rail under
the load and the ballast forces of the sleepers from -d/2 to 5d/2 (a defective sleeper's own: its chain's), raw and
after the same zero-phase 2 kHz low-pass of both (as benchmarks/bench_sleepers.py, for the same reason).

Cost: RailContact (native, hertz contract), 2 contacts, with 0 and 3 defective sleepers within reach, instructions per
step (valgrind) side by side.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from railgreen import paper_track
from bench_fmu_step import DT, c_instructions_per_step, c_us_per_step
from railgreen.build import build_contact_fmu, support_rows
from railgreen.contact_model import defects_of
from railgreen.defects import solve_sample
from railgreen.fe_newmark import simulate_moving_load_fe
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.streaming import RailStream
from railgreen.track import Defect, default_track_path

SPEED, X0, LOAD, RAMP, LOW_PASS = 40.0, -2.0, 1e5, 0.02, 2000.0  # m/s, m, N, s, Hz


def load_history(t: np.ndarray) -> np.ndarray:
    rise = np.minimum(t / RAMP, 1.0)
    return LOAD * rise * rise * (3 - 2 * rise)


def kernel_run(track, settings: KernelSettings, defects: tuple[Defect, ...], sleepers: np.ndarray, force: np.ndarray,
               position: np.ndarray, cache: Path) -> dict[str, np.ndarray]:
    """The load on the periodic kernel with the defects' correction: w under the load, Q_ballast at the sleepers."""
    kernel = cached_kernel(track, settings, cache)[0]
    ballast = cached_kernel(track, replace(settings, quantity="Q_ballast"), cache)[0]
    chains = defects_of(support_rows(track, defects))
    x_d = chains.positions
    streams = [RailStream(kernel, 1 + x_d.size), RailStream(ballast, 1 + x_d.size, tuple(sleepers))]
    for stream in streams:
        stream.start(np.zeros(1 + x_d.size), np.concatenate([position[:1] - SPEED * settings.dt, x_d]), static=False)
    load, reaction, speeds = np.zeros(1), np.zeros(x_d.size), np.concatenate([[SPEED], np.zeros(x_d.size)])
    w, q = [], []
    for f, x in zip(force, position):
        c0, c1 = streams[0].compliance_matrices(speeds)  # one sample ahead: the load at x, the defects standing
        w_known = streams[0].predicted(0, speeds) + c1 @ np.concatenate([load, reaction])
        sources = np.concatenate([[x], x_d])
        load, w_load, reaction, own = solve_sample(chains, settings.dt, w_known, c0, 1, lambda *_: np.array([f]))
        for stream in streams:
            stream.advance(1)
            stream.set_inputs(np.concatenate([load, reaction]), sources)
        values = streams[1].displacements()[1 + x_d.size:].copy()
        for j, xj in enumerate(x_d):
            values[np.isclose(sleepers, xj)] = own[1, j]
        w.append(w_load[0])
        q.append(values)
    return {"w": np.array(w), "Q_ballast": np.array(q)}


def errors(ours: np.ndarray, fe: np.ndarray, dt: float) -> tuple[float, float]:
    sos = butter(8, LOW_PASS, fs=1 / dt, output="sos")
    peak = np.abs(fe).max()
    raw = np.abs(ours - fe).max() / peak
    smooth = np.abs(sosfiltfilt(sos, ours, axis=0) - sosfiltfilt(sos, fe, axis=0)).max() / peak
    return float(raw), float(smooth)


def accuracy(duration: float, cache: Path) -> None:
    track, settings = paper_track(), KernelSettings()
    d, dt = track.d, settings.dt
    sleepers = np.array([-0.5, 0.5, 1.5, 2.5]) * d
    t = dt * np.arange(1, int(round(duration / dt)) + 1)
    force, position = load_history(t), X0 + SPEED * t
    cases = {"ballast 0.5 at d/2, pad 0.5 at 3d/2": (Defect(0.5 * d, ballast_factor=0.5), Defect(1.5 * d, pad_factor=0.5)),
             "hanging 1 mm at d/2": (Defect(0.5 * d, gap=1e-3),),
             "hanging 3 mm at d/2": (Defect(0.5 * d, gap=3e-3),)}
    print("| case | quantity | FE peak | raw error / peak | low-passed (2 kHz) |\n|---|---|---|---|---|")
    for label, defects in cases.items():
        ours = kernel_run(track, settings, defects, sleepers, force, position, cache)
        fe = simulate_moving_load_fe(track, np.concatenate([[0.0], force]), np.concatenate([[X0], position]), dt=dt,
                                     defects=defects, sleepers=tuple(sleepers))
        rows = [("w under the load", ours["w"], fe["w"][1:, 0], "mm", 1e3)]
        rows += [(f"Q_ballast at {x / d:+.1f} d", ours["Q_ballast"][:, k], fe["Q_ballast"][1:, k], "kN", 1e-3)
                 for k, x in enumerate(sleepers)]
        for name, a, b, unit, scale in rows:
            if not np.abs(b).max():  # a sleeper that never lands: both must say 0
                print(f"| {label} | {name} | 0 (never touches) | kernel's largest {np.abs(a).max():.3g} {unit[1:]} | |")
                continue
            raw, smooth = errors(a, b, dt)
            print(f"| {label} | {name} | {scale * np.abs(b).max():.4g} {unit} | {100 * raw:.3f} % | {100 * smooth:.3f} % |",
                  flush=True)


def cost(instructions: bool) -> None:
    """2 contacts at 40 m/s with 0 and 3 defective sleepers where they pass in the timed steps: native C loop."""
    track_file = default_track_path()
    defective = Path(tempfile.mkdtemp()) / "defective.toml"
    defective.write_text(track_file.read_text() + "".join(
        f'\n[[defect]]\nsleeper = "{x:.6g} m"\n{key}\n' for x, key in
        ((0.349, "gap = \"1 mm\""), (1.047, "ballast_factor = 0.5"), (1.745, "pad_factor = 0.5"))))
    tmp, positions = Path(tempfile.mkdtemp()), (-3.5, -6.0)  # after the untimed memory (4 m) at 0.5 and -2 m
    fmus = [build_contact_fmu(contract="suspension", contacts=2, out=tmp / f"rail-{k}.fmu", track_file=track,
                              initial_positions=positions, runtime="native", progress=False)["fmu"]
            for k, track in enumerate((track_file, defective))]
    warmup, steps = int(round(KernelSettings().memory / DT)), 1000
    rounds = [[c_us_per_step(Path(f), tmp, warmup, steps, positions=positions) for f in fmus] for _ in range(3)]
    times = [min(r[k] for r in rounds) for k in range(2)]
    line = f"cost, native, 2 contacts: 3 defects {times[1]:.2f} us/step, none {times[0]:.2f} ({times[1] / times[0]:.2f} x)"
    if instructions and shutil.which("valgrind"):
        counts = [c_instructions_per_step(Path(f), tmp, warmup, steps, positions=positions) for f in fmus]
        line += f"; instructions {counts[1]:.0f} vs {counts[0]:.0f} ({counts[1] / counts[0]:.2f} x)"
    print(line)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.12, help="s")
    parser.add_argument("--cache-dir", type=Path, default=Path(".cache") / "kernels")
    parser.add_argument("--cost-only", action="store_true", help="only the cost (about 1 min; 3 more with --instructions)")
    parser.add_argument("--instructions", action="store_true", help="count instructions per step with valgrind")
    args = parser.parse_args(argv)
    if not args.cost_only:
        accuracy(args.duration, args.cache_dir)
    cost(args.instructions)


if __name__ == "__main__":
    sys.exit(main())
