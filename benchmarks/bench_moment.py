"""The rail's bending moment (kernel quantity M, sagging positive): the figures of docs/kernel.md.

    python benchmarks/bench_moment.py        # about 1 min the first time (two M kernels build, then cached)

1. Against the independent FE model (railgreen.fe_track.fe_moment, the element moment at its midpoint) for a unit
   force at midspan: |FE - railgreen| of the moment under the load, per mesh (32/64/128 elements a span) and
   Richardson-extrapolated from the two finer ones, beside the load and either side of the sleeper at d/2.
2. Statics against the Euler-Bernoulli beam on a Winkler foundation of the same smeared stiffness, F / (4 beta).
3. The M kernel's own checks from its build metadata, coarse (dt = 0.1 ms, 2.2 kHz) and default settings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from railgreen import paper_track
from railgreen.fe_track import fe_moment
from railgreen.free_rail import beam_on_foundation_receptance
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.receptance import STATIC_HZ, static_receptance, vertical_receptance
from railgreen.supports import support_stiffness

FREQUENCIES = np.array([0.0, 10.0, 148.0, 460.0, 772.0, 1000.0, 1500.0, 2000.0])  # Hz, 0: statics
MESHES = (32, 64, 128)
CACHE = Path(__file__).resolve().parents[1] / ".cache" / "kernels"


def moment(track, x: float, xi: float, f_hz: np.ndarray) -> np.ndarray:
    """railgreen's moment (N m/N), f = 0 the static one."""
    values = vertical_receptance(track, [x], [xi], np.where(f_hz == 0, STATIC_HZ, f_hz), response="M")[:, 0, 0]
    return np.where(f_hz == 0, values.real, values)


def fe_table(track) -> None:
    under_load = np.abs(moment(track, 0.0, 0.0, FREQUENCIES))
    print("|FE - railgreen| / |M under the load|, source at midspan; f (Hz):", " ".join(f"{f:g}" for f in FREQUENCIES))
    receivers = {"beside the load": lambda h: h / 2, "left of the sleeper": lambda h: track.d / 2 - h / 2,
                 "right of the sleeper": lambda h: track.d / 2 + h / 2}
    for name, place in receivers.items():
        differences = []
        for per_bay in MESHES:
            x = place(track.d / per_bay)
            differences.append(fe_moment(track, x, 0.0, FREQUENCIES, n_bays=80, per_bay=per_bay)
                               - moment(track, x, 0.0, FREQUENCIES))
            relative = np.abs(differences[-1]) / under_load
            print(f"  {name:21s} {per_bay:4d}/span ", " ".join(f"{e:.1e}" for e in relative))
        richardson = np.abs(4 * differences[-1] - differences[-2]) / 3
        print(f"  {name:21s} Richardson", " ".join(f"{e:.1e}" for e in richardson / under_load))


def static_table(track) -> None:
    omega = np.array([2 * np.pi * STATIC_HZ])
    foundation = support_stiffness(track, omega)[:, 1, 1] / track.d
    beta = (foundation[0].real / (4 * track.bending_stiffness)) ** 0.25
    euler = 1 / (4 * beta)
    positions = np.linspace(-track.d / 2, track.d / 2, 41)[:-1]
    under_load = np.diag(static_receptance(track, positions, positions, response="M"))
    smeared = beam_on_foundation_receptance(track, [0.0], omega, foundation, "M")[0, 0].real
    print(f"static moment under the load vs F/(4 beta) = {euler:.4f} N m/N (beta d = {beta * track.d:.2f}): "
          f"midspan {under_load[20] / euler - 1:+.1%}, over a sleeper {under_load[0] / euler - 1:+.1%}, "
          f"mean over a bay {under_load.mean() / euler - 1:+.1%}; smeared Timoshenko rail {smeared / euler - 1:+.1%}")


def kernel_table(track) -> None:
    for name, settings in (("coarse", KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ, quantity="M")),
                           ("default", KernelSettings(quantity="M"))):
        meta = cached_kernel(track, settings, CACHE)[0].metadata
        accuracy = meta["accuracy"]
        print(f"M kernel, {name} (f_max {settings.f_max:g} Hz, dt {settings.dt:g} s): interpolation "
              f"{accuracy['max_error_over_peak']:.1e}, static sum {accuracy['static_error_over_static_peak']:.1e}, "
              f"far-field fit {meta['far_field']['max_error_over_peak']:.1e} ({meta['far_field']['poles']} poles), "
              f"SVD rank {meta['svd_rank']}, at the taper's start {meta['peak_at_range_over_peak']:.1%} of the peak, "
              f"{meta['stored_bytes'] / 1e6:.1f} MB, built in {meta['build_seconds']:.0f} s")


if __name__ == "__main__":
    paper = paper_track()
    fe_table(paper)
    static_table(paper)
    kernel_table(paper)
