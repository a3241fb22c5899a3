"""Receptance speed: 29 receivers x 481 sources x 2201 frequencies, vectorised vs a per-frequency loop.

    python benchmarks/bench_receptance.py

Receivers: 29 points across one bay; sources: -6 m .. +6 m every 2.5 cm (the kernel's layout).
Also times the paper's dense n = 60 sector on a tenth of the frequencies, for scale. All timings
come from this one run, so the ratios are meaningful even on a noisy machine.
"""

from __future__ import annotations

import time

import numpy as np

from railgreen import paper_track
from railgreen.receptance import vertical_receptance


def _timed(fn) -> tuple[float, np.ndarray]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main() -> None:
    track = paper_track()
    x = np.linspace(-track.d / 2, track.d / 2, 29)
    xi = np.linspace(-6.0, 6.0, 481)
    f = np.linspace(1.0, 2200.0, 2201)
    t_vec, fast = _timed(lambda: vertical_receptance(track, x, xi, f))
    t_loop, slow = _timed(lambda: np.concatenate([vertical_receptance(track, x, xi, [fk]) for fk in f]))
    assert np.allclose(fast, slow, rtol=0, atol=1e-13 * np.abs(fast).max())
    sub = f[::10]
    t_dense, _ = _timed(lambda: vertical_receptance(track, x, xi, sub, n_sleepers=60))
    t_dense_full = t_dense * f.size / sub.size
    print(f"receptance {x.size} receivers x {xi.size} sources x {f.size} frequencies "
          f"({fast.size / 1e6:.1f} M values), infinite periodic track")
    print(f"  vectorised             {t_vec:7.2f} s   (target <= 10 s)")
    print(f"  per-frequency loop     {t_loop:7.2f} s   ratio loop / vectorised = {t_loop / t_vec:5.1f}")
    print(f"  dense n = 60 (paper)   {t_dense_full:7.2f} s   (from {sub.size} frequencies) "
          f"ratio dense / vectorised = {t_dense_full / t_vec:5.1f}")


if __name__ == "__main__":
    main()
