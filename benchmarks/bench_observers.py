"""The observers' velocity, acceleration and bending moment against the independent FE model: v_obs, a_obs and M_obs
(and w_obs beside them) at midspan (x = 0) and a quarter span (x = d/4) under a moving load, from their kernels (the
FMUs' RailStream, default settings) and from railgreen.fe_newmark.simulate_moving_load_fe (the appendix typed
literally, Newmark at the same dt: its velocity and acceleration are Newmark's, its moment the elements'
-E I (theta_2 - theta_1) / h between their midpoints).

    python benchmarks/bench_observers.py           # about 10 min (the v, a, M kernels build once, ~45-60 s each)
    python benchmarks/bench_observers.py --near-f-max 4400 --method exact --frequencies 0   # a variation

--near-f-max sets the v and a kernels' near band (KernelSettings.near_f_max; default: the widest dt allows),
--method the convolution (fast, the default, or exact: the table oracle); --direct HZ takes w, v and a instead from
eq. (6) summed directly over that band (railgreen.moving_load.moving_load_response: no tables, grids or far field),
v and a as the third-order backward differences of its samples (the v and a kernels' rule): what the band alone gives.

Cases, from rest, at 40 m/s from x = -2 m (bench_sleepers.py's): a 100 kN load ramped up over 20 ms, then constant,
and a 100 kN harmonic load at 150 Hz and 500 Hz. Errors: the largest difference over the run, of the FE peak (64
elements a span), raw; and after the same zero-phase low-pass (8th-order Butterworth at 2 kHz) of both, of the
low-passed FE peak, 5 ms at each end left out (the filter's edge transients); then the low-passed error against the
FE model of 128 elements a span, and the FE model's own convergence: its 64-element
solution against 128 elements, raw and low-passed, so the reader sees what limits the comparison. A moving point load
on a Timoshenko rail makes the rail's slope jump under it (F / (kappa G A)): as it passes an observer, v jumps by V
times that, a carries a Dirac pulse and M a kink; the FE model spreads the load over the element under it (linear
shape functions) and resolves these over one element (h / V = 0.27 ms at 64 a span), the kernel over its band.
Newmark's acceleration also rings at the Nyquist frequency after each node crossing (the trapezoidal rule does not
damp it): the FE model's raw peak of a is a spike that grows as the mesh is refined, so only its low-passed
figures compare.
"""

from __future__ import annotations

import numpy as np
from bench_sleepers import LOAD, SPEED, X0, arguments, errors, kernel_run, load_history, quantity_kernels

from railgreen import paper_track
from railgreen.fe_newmark import simulate_moving_load_fe
from railgreen.green import Band
from railgreen.kernel_build import _lag_derivative
from railgreen.moving_load import moving_load_response
from railgreen.kernel import OBSERVER_QUANTITIES, KernelSettings

QUANTITIES = ("w", *OBSERVER_QUANTITIES)
UNITS = {"w": "m", "v": "m/s", "a": "m/s2", "M": "N m"}
EDGE = 5e-3  # s: left out of the low-passed comparison at each end (the zero-phase filter's edge transients)


def fe_run(track, observers: np.ndarray, force: np.ndarray, position: np.ndarray, dt: float, per_bay: int) -> dict:
    """The quantities at the observers from the FE model (simulate_moving_load_fe's observer outputs), at the times
    dt, 2 dt, ... of force and position (its row 0, the start at rest, left out)."""
    fe = simulate_moving_load_fe(track, np.concatenate([[0.0], force]), np.concatenate([position[:1] - SPEED * dt,
                                                                                          position]),
                                 dt=dt, observers=tuple(observers), per_bay=per_bay)
    return {quantity: fe[f"{quantity}_obs"][1:] for quantity in QUANTITIES}


def direct_run(track, observers: np.ndarray, force: np.ndarray, position: np.ndarray, dt: float, f_max: float) -> dict:
    """w (m), v, a at the observers from eq. (6) summed directly over the band f_max (Hz), at the times of force and
    position, from rest; v and a its samples' lag derivatives (kernel_build's rule: a repeated last sample takes the
    static remainder it puts there)."""
    w = moving_load_response(track, observers, np.concatenate([[0.0], force]),
                             np.concatenate([position[:1] - SPEED * dt, position]), dt, band=Band(f_max))[1:]
    v = _lag_derivative(np.vstack([w, w[-1:]]), dt, 3)[:-1]
    return {"w": w, "v": v, "a": _lag_derivative(np.vstack([v, v[-1:]]), dt, 3)[:-1]}


def main(argv: list[str] | None = None) -> None:
    args = arguments(__doc__.splitlines()[0], argv, near_band=True)
    track, settings = paper_track(), KernelSettings(near_f_max=args.near_f_max)
    kernels = quantity_kernels(QUANTITIES, args.cache_dir, settings)
    print(f"load {LOAD:g} N at {SPEED:g} m/s from x = {X0:g} m")
    observers, names = np.array([0.0, track.d / 4]), ("midspan", "quarter span")
    dt = settings.dt
    t = dt * np.arange(1, int(round(args.duration / dt)) + 1)
    position = X0 + SPEED * t
    fine, edge = 2 * args.per_bay, int(round(EDGE / dt))
    print(f"| load | observer | quantity | FE peak | raw error / peak | low-passed (2 kHz) | low-passed, FE {fine} | "
          f"FE {args.per_bay} vs {fine} raw | FE low-passed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for f_hz in (float(f) for f in args.frequencies.split(",")):
        force = load_history(t, f_hz)
        ours = kernel_run(kernels, observers, force, position, args.method)
        if args.direct:
            ours.update(direct_run(track, observers, force, position, dt, args.direct))
        fe, finer = (fe_run(track, observers, force, position, dt, n) for n in (args.per_bay, fine))
        for k, name in enumerate(names):
            for quantity in QUANTITIES:
                ref = fe[quantity][:, k:k + 1]
                best = finer[quantity][:, k:k + 1]
                raw, smooth = errors(ours[quantity][:, k:k + 1], ref, dt, edge)
                _, smooth_fine = errors(ours[quantity][:, k:k + 1], best, dt, edge)
                own_raw, own_smooth = errors(ref, best, dt, edge)
                label = f"{f_hz:g} Hz" if f_hz else "constant"
                print(f"| {label} | {name} | {quantity} | {np.abs(ref).max():.4g} {UNITS[quantity]} | {100 * raw:.3f} % | "
                      f"{100 * smooth:.3f} % | {100 * smooth_fine:.3f} % | {100 * own_raw:.3f} % | "
                      f"{100 * own_smooth:.3f} % |", flush=True)


if __name__ == "__main__":
    main()
