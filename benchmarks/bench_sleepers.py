"""The sleeper outputs against the independent FE model: rail-seat force Q_pad, ballast force Q_ballast and sleeper
displacement z_sleeper at three sleepers under a moving load, from their kernels (the FMUs' RailStream, default
settings) and from railgreen.fe_newmark (the appendix typed literally, 64 elements a span, Newmark at the same dt).

    python benchmarks/bench_sleepers.py            # about 2 min (the three sleeper kernels build once, ~50 s each)

Cases, both from rest (the kernel's history and the FE model start at rest alike): a 100 kN load ramped up over
20 ms, then constant, moving at 40 m/s from x = -2 m over the sleepers at -d/2, d/2, 3d/2; and a 100 kN harmonic
load (150 Hz, 500 Hz) moving the same way. Errors: the largest difference over the run, of the FE peak, raw and
after the same zero-phase low-pass (8th-order Butterworth at 2 kHz) of both: a point load passing over a sleeper
makes the pad's damping force jump (c_pad v F / (kappa G A), 1.2 kN here: the Timoshenko rail's shear slope jump
under the load), a feature no band-limited kernel resolves and the FE model resolves only to its element; the
low-passed figure compares what both represent. The FE model's own raw Q_pad is not converged at that instant either:
the last column is its difference between 64 and 2 x 64 elements a span.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from railgreen import paper_track
from railgreen.fe_newmark import build_fe_newmark
from railgreen.kernel import KernelSettings, SLEEPER_QUANTITIES
from railgreen.kernel_build import cached_kernel
from railgreen.streaming import METHODS, RailStream

SPEED, X0, LOAD = 40.0, -2.0, 1e5  # m/s, m, N
RAMP = 0.02  # s: the constant load's smooth rise
LOW_PASS = 2000.0  # Hz


def load_history(t: np.ndarray, f_hz: float) -> np.ndarray:
    """The load (N) at times t (s): ramped constant (f_hz = 0) or harmonic."""
    if f_hz:
        return LOAD * np.sin(2 * np.pi * f_hz * t)
    rise = np.minimum(t / RAMP, 1.0)
    return LOAD * rise * rise * (3 - 2 * rise)


def kernel_run(kernels: dict, receivers: np.ndarray, force: np.ndarray, position: np.ndarray,
               method: str = "fast") -> dict:
    """Each quantity at the receivers (m; the sleepers, or bench_observers.py's observers), sample by sample (the load's
    force and position at dt, 2 dt, ..., from rest), from its kernel by the convolution `method`."""
    out = {}
    for quantity, kernel in kernels.items():
        stream = RailStream(kernel, 1, tuple(receivers), method=method)
        stream.start(np.zeros(1), position[:1] - SPEED * kernel.dt, static=False)
        rows = []
        for f, x in zip(force, position):
            stream.advance(1)
            stream.set_inputs(np.array([f]), np.array([x]))
            rows.append(stream.displacements()[1:])
        out[quantity] = np.array(rows)
    return out


def fe_run(track, sleepers: np.ndarray, force: np.ndarray, position: np.ndarray, dt: float, per_bay: int) -> dict:
    """The same quantities from the FE model's rail and sleeper DOFs (pad and ballast Kelvin elements)."""
    fe = build_fe_newmark(track, n_bays=120, per_bay=per_bay, dt=dt)
    mesh = fe.mesh
    nearest = [int(np.argmin(np.abs(mesh.x0 + mesh.h * mesh.sleeper_nodes - x))) for x in sleepers]
    rail, sleeper = mesh.rail[mesh.sleeper_nodes[nearest], 1], mesh.sleeper[nearest, 1]
    rows = []
    for f, x in zip(force, position):
        fe.step(np.array([x]), np.array([f]))
        w, z, vw, vz = fe.u[rail], fe.u[sleeper], fe.v[rail], fe.v[sleeper]
        rows.append([track.k_rz * (w - z) + track.c_rz * (vw - vz), track.k_bz * z + track.c_bz * vz, z])
    rows = np.array(rows)
    return {quantity: rows[:, q] for q, quantity in enumerate(SLEEPER_QUANTITIES)}


def errors(kernel: np.ndarray, fe: np.ndarray, dt: float, edge: int = 0) -> tuple[float, float]:
    """(raw, low-passed) largest difference over the FE peak, worst receiver; edge > 0: the low-passed difference
    leaves out that many samples at each end (the zero-phase filter's edge transients) and is over the low-passed FE
    peak (for a quantity whose raw peak is a spike of the FE mesh, not the signal both represent)."""
    sos = butter(8, LOW_PASS, fs=1 / dt, output="sos")
    peak = np.abs(fe).max(axis=0)
    raw = np.abs(kernel - fe).max(axis=0) / peak
    ours, theirs = (sosfiltfilt(sos, values, axis=0)[edge:len(values) - edge] for values in (kernel, fe))
    smooth = np.abs(ours - theirs).max(axis=0) / (np.abs(theirs).max(axis=0) if edge else peak)
    return float(raw.max()), float(smooth.max())


def positive(kind: type) -> Callable[[str], float | int]:
    """An argparse type: a positive number of this kind (float or int), refused in one line naming the value."""
    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not (np.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a positive {kind.__name__}, got {text!r}")
        return value
    return parse


def arguments(description: str, argv: list[str] | None, observers: bool = False) -> argparse.Namespace:
    """The options of the moving-load benchmarks against the FE model (this one, bench_observers.py; observers: with
    that one's --near-f-max, --direct, --dt and --fe-refine)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--method", choices=METHODS, default="fast", help="the convolution (exact: the table oracle)")
    if observers:
        parser.add_argument("--near-f-max", type=float, default=None, metavar="HZ",
                            help="KernelSettings.near_f_max (default: the widest band dt allows)")
        parser.add_argument("--direct", type=float, default=None, metavar="HZ",
                            help="w, v, a from eq. (6) summed directly over this band instead of their kernels")
        parser.add_argument("--dt", type=positive(float), default=KernelSettings.dt, metavar="S",
                            help="the kernels' step (KernelSettings.dt), also the FE model's (default %(default)g s)")
        parser.add_argument("--fe-refine", type=positive(int), default=1, metavar="N",
                            help="also the FE model at dt / N, sampled at the kernels' times (default 1: not run)")
    parser.add_argument("--duration", type=float, default=0.12, help="s (default 0.12: the load passes x = 0 to 2 m)")
    parser.add_argument("--frequencies", default="0,150,500", help="Hz, 0: the ramped constant load")
    parser.add_argument("--per-bay", type=int, default=64, help="FE elements a span (the check: twice as many)")
    parser.add_argument("--cache-dir", type=Path, default=Path(".cache") / "kernels")
    return parser.parse_args(argv)


def quantity_kernels(quantities: tuple[str, ...], cache_dir: Path, settings: KernelSettings = KernelSettings()) -> dict:
    """The paper track's kernel of each quantity at these settings (cached), saying how long they took."""
    started = time.perf_counter()
    kernels = {q: cached_kernel(paper_track(), replace(settings, quantity=q), cache_dir)[0] for q in quantities}
    print(f"kernels of {', '.join(quantities)} ready in {time.perf_counter() - started:.0f} s")
    return kernels


def main(argv: list[str] | None = None) -> None:
    args = arguments(__doc__.splitlines()[0], argv)
    track, settings = paper_track(), KernelSettings()
    kernels = quantity_kernels(SLEEPER_QUANTITIES, args.cache_dir)
    sleepers = np.array([-0.5, 0.5, 1.5]) * track.d
    dt = settings.dt
    t = dt * np.arange(1, int(round(args.duration / dt)) + 1)
    position = X0 + SPEED * t
    print(f"| load | quantity | FE peak | raw error / peak | low-passed (2 kHz) error / peak | FE {args.per_bay} vs "
          f"{2 * args.per_bay} a span, raw |")
    print("|---|---|---|---|---|---|")
    for f_hz in (float(f) for f in args.frequencies.split(",")):
        force = load_history(t, f_hz)
        ours = kernel_run(kernels, sleepers, force, position, args.method)
        fe, finer = (fe_run(track, sleepers, force, position, dt, n) for n in (args.per_bay, 2 * args.per_bay))
        for quantity in SLEEPER_QUANTITIES:
            raw, smooth = errors(ours[quantity], fe[quantity], dt)
            own, _ = errors(fe[quantity], finer[quantity], dt)
            unit = "m" if quantity == "z_sleeper" else "N"
            label = f"{f_hz:g} Hz" if f_hz else "constant"
            print(f"| {label} | {quantity} | {np.abs(fe[quantity]).max():.4g} {unit} | {100 * raw:.3f} % | "
                  f"{100 * smooth:.3f} % | {100 * own:.3f} % |", flush=True)

if __name__ == "__main__":
    main()
