"""How much of a wheel's rail displacement comes from the other wheel of a bogie, versus frequency.

    python examples/bogie_wave_coupling.py --out results

Two contacts at 40 m/s, a wheelbase apart (1.8 m and 2.5 m). The front wheel carries a harmonic
force of 1 N at f, the rear one none; the rail runtime (RailStream, the engine inside the RailTrack
FMU) gives the rail displacement at both contacts with the cross terms on (the FMU's
cross_coupling = true). With them off the rear contact sees nothing, by construction. The measure
is the ratio of the harmonic displacement amplitudes, rear / front, over the last 0.05 s; beside it
the stationary ratio |R(x, x - b, f)| / |R(x, x, f)| from the infinite-track receptance.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from railgreen import paper_track
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.receptance import vertical_receptance
from railgreen.streaming import RailStream

SPEED = 40.0
FREQUENCIES = np.array([50, 100, 148, 200, 300, 460, 600, 700, 772, 850, 1000, 1250, 1500, 2000], dtype=float)
WHEELBASES = (1.8, 2.5)
DURATION = 0.15
CACHE = Path(__file__).resolve().parents[1] / ".cache" / "kernels"


def moving_ratio(kernel, wheelbase: float, frequency: float) -> float:
    """Rear / front harmonic displacement amplitude, both contacts moving, force on the front one."""
    dt = kernel.dt
    stream = RailStream(kernel, 2, cross_coupling=True)
    stream.start([0.0, 0.0], [0.0, -wheelbase], static=False)
    steps = int(round(DURATION / dt))
    w = np.zeros((steps, 2))
    for k in range(1, steps):
        t = k * dt
        stream.advance(1)
        stream.set_inputs([np.sin(2 * np.pi * frequency * t), 0.0], [SPEED * t, SPEED * t - wheelbase])
        w[k] = stream.displacements()
    tail = w[int(round((DURATION - 0.05) / dt)):]
    amplitude = (tail.max(axis=0) - tail.min(axis=0)) / 2
    return float(amplitude[1] / amplitude[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--dt", type=float, default=1e-4, help="kernel time step, s (coarse is enough here)")
    args = parser.parse_args()
    track = paper_track()
    kernel, _ = cached_kernel(track, KernelSettings(dt=args.dt), CACHE, progress=True)
    rows, curves = [], {}
    for b in WHEELBASES:
        stationary = np.abs(vertical_receptance(track, [0.0], [0.0, -b], FREQUENCIES)[:, 0])
        static_ratio = stationary[:, 1] / stationary[:, 0]
        moving = np.array([moving_ratio(kernel, b, f) for f in FREQUENCIES])
        curves[b] = (static_ratio, moving)
    header = "| f (Hz) | " + " | ".join(f"b = {b} m moving | b = {b} m stationary" for b in WHEELBASES) + " |"
    rows = [header, "|---" * (1 + 2 * len(WHEELBASES)) + "|"]
    for i, f in enumerate(FREQUENCIES):
        cells = " | ".join(f"{curves[b][1][i]:.3f} | {curves[b][0][i]:.3f}" for b in WHEELBASES)
        rows.append(f"| {f:g} | {cells} |")
    table = "\n".join(rows)
    print("rear / front rail displacement amplitude, force on the front wheel only (cross terms on; off: 0)")
    print(table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for b, (static_ratio, moving) in curves.items():
        line, = ax.semilogy(FREQUENCIES, moving, "o-", label=f"wheelbase {b} m, moving at 40 m/s")
        ax.semilogy(FREQUENCIES, static_ratio, "--", color=line.get_color(), label=f"wheelbase {b} m, stationary")
    ax.axvline(772, color="grey", lw=0.8)
    ax.text(780, ax.get_ylim()[0] * 2, "pinned-pinned", color="grey")
    ax.set(xlabel="excitation frequency (Hz)", ylabel="rear / front displacement amplitude",
           title="Wave coupling between the wheels of a bogie through the rail")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "bogie_wave_coupling.png", dpi=110)
    (args.out / "bogie_wave_coupling.md").write_text(table + "\n")
    print(f"plot: {args.out / 'bogie_wave_coupling.png'}")


if __name__ == "__main__":
    main()
