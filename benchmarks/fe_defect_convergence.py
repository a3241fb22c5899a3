"""The FE reference's own convergence over a hanging sleeper: elements per span and Newmark step.

    python benchmarks/fe_defect_convergence.py            # about 3 min on one core

A 100 kN load moving at 40 m/s from x = -2.5 m (static start) over the sleeper at d/2 hanging 1 mm above its ballast
(railgreen.fe_newmark: the ballast carries max(0, k_bz (z - gap) + c_bz dz/dt) once the sleeper is down by the gap),
on 120 spans of free-ended rail. Per mesh (elements per span) and step: the peak rail displacement under the load,
the peak ballast force of the hanging sleeper and of its neighbours at -d/2 and 3d/2, and each one's difference from
the finest run (the last row) in % of its value there; and the largest difference over the whole run (at the coarsest
step's times) of w and of the hanging sleeper's ballast force, in % of the finest run's peak.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from railgreen import paper_track
from railgreen.fe_newmark import simulate_moving_load_fe
from railgreen.track import Defect

SPEED, X0, LOAD = 40.0, -2.5, 1e5  # m/s, m, N
SLEEPERS = (-0.5, 0.5, 1.5)  # x d: the neighbour behind, the hanging sleeper, the neighbour ahead


def run(per_bay: int, dt: float, gap: float, duration: float, stride: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The peaks (4,) of w under the load (m) and of the ballast force at each of SLEEPERS (N); their histories
    (steps, 4) at every stride-th step from t = 0; the run's wall time (s)."""
    track = paper_track()
    steps = int(round(duration / dt)) + 1
    forces = np.full(steps, LOAD)
    positions = X0 + SPEED * dt * np.arange(steps)
    started = time.perf_counter()
    out = simulate_moving_load_fe(track, forces, positions, dt, defects=(Defect(0.5 * track.d, gap=gap),),
                                  sleepers=[s * track.d for s in SLEEPERS], per_bay=per_bay, static_start=True)
    wall = time.perf_counter() - started
    history = np.column_stack([out["w"][:, 0], out["Q_ballast"]])
    return history.max(axis=0), history[::stride], wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-bay", default="32,64,128", help="elements per span, coarse to fine")
    parser.add_argument("--dt", default="2.5e-5,1.25e-5", help="Newmark steps (s), coarse to fine")
    parser.add_argument("--gap", type=float, default=1e-3, help="m")
    parser.add_argument("--duration", type=float, default=0.15, help="s (the load passes the sleeper at 0.071 s)")
    args = parser.parse_args(argv)
    meshes = [int(n) for n in args.per_bay.split(",")]
    steps = [float(dt) for dt in args.dt.split(",")]
    coarsest = steps[0]
    runs = {(n, dt): run(n, dt, args.gap, args.duration, int(round(coarsest / dt))) for dt in steps for n in meshes}
    peak, finest, _ = runs[meshes[-1], steps[-1]]
    print(f"100 kN at {SPEED:g} m/s over the sleeper at d/2 hanging {1e3 * args.gap:g} mm; differences from "
          f"{meshes[-1]} elements a span at {1e6 * steps[-1]:g} us")
    print("| elements/span | dt (us) | w max (mm) | Q_ballast max at -d/2, d/2, 3d/2 (kN) | "
          "peaks' difference from the finest (%): w, Q_ballast at -d/2, d/2, 3d/2 | "
          "largest difference over the run (% of peak): w, Q_ballast at d/2 | run (s) |")
    print("|---|---|---|---|---|---|---|")
    for (n, dt), (value, history, wall) in runs.items():
        peaks = ", ".join(f"{100 * (v / f - 1):+.3f}" for v, f in zip(value, peak))
        worst = np.abs(history - finest).max(axis=0) / peak
        forces = ", ".join(f"{1e-3 * q:.3f}" for q in value[1:])
        print(f"| {n} | {1e6 * dt:g} | {1e3 * value[0]:.5f} | {forces} | {peaks} | {100 * worst[0]:.3f}, "
              f"{100 * worst[2]:.3f} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
