"""The observers' velocity, acceleration and bending moment against the independent FE model: v_obs, a_obs and M_obs
(and w_obs beside them) at midspan (x = 0) and a quarter span (x = d/4) under a moving load, from their kernels (the
FMUs' RailStream, default settings) and from railgreen.fe_newmark.simulate_moving_load_fe (the appendix typed
literally, Newmark at the same dt: its velocity and acceleration are Newmark's, its moment the elements'
-E I (theta_2 - theta_1) / h between their midpoints).

    python benchmarks/bench_observers.py           # about 10 min (the v, a, M kernels build once, ~45-60 s each)
    python benchmarks/bench_observers.py --near-f-max 4400 --method exact --frequencies 0   # a variation
    python benchmarks/bench_observers.py --dt 1.25e-5 --fe-refine 4 --frequencies 0   # against a converged FE model

--near-f-max sets the v and a kernels' near band (KernelSettings.near_f_max; default: the widest dt allows),
--method the convolution (fast, the default, or exact: the table oracle); --direct HZ takes w, v and a instead from
eq. (6) summed directly over that band (railgreen.moving_load.moving_load_response: no tables, grids or far field),
v and a as the third-order backward differences of its samples (the v and a kernels' rule): what the band alone gives.
--dt S sets the kernels' step (KernelSettings.dt, default 25 us; a new dt builds its four kernels once) and with it
the FE model's. --fe-refine N (default 1: not run) adds the FE model of 128 elements a span at dt / N, its every N-th
row (the kernels' times, checked), after a zero-phase anti-aliasing low-pass (8th-order Butterworth at 0.8 of dt's
Nyquist frequency: Newmark's a rings at its own Nyquist frequency, which every 4th row folds to 0 Hz, 170-670 % of
the low-passed peak without it): three more columns, the error against it raw and low-passed, and the 128-element
model at dt against it low-passed (the FE model's own time step error), so one reads railgreen against a reference
converged in space and time.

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
from scipy.signal import butter, sosfiltfilt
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
ANTI_ALIAS = 0.8  # of dt's Nyquist frequency: the FE model at dt / N is low-passed there before every N-th row is taken


def fe_run(track, observers: np.ndarray, f_hz: float, dt: float, steps: int, per_bay: int, refine: int = 1) -> dict:
    """The quantities at the observers from the FE model (simulate_moving_load_fe's observer outputs) under the load
    (load_history(f_hz), at SPEED from X0, from rest), Newmark at dt / refine (s), at the kernels' times dt, 2 dt, ...,
    steps dt: its every refine-th row (its row k is time k dt / refine; row 0, the start at rest, left out), refine > 1
    after a zero-phase anti-aliasing low-pass at ANTI_ALIAS of dt's Nyquist frequency (Newmark's ringing at its own
    Nyquist frequency would fold to 0 Hz)."""
    dt_fe = dt / refine
    t_fe = dt_fe * np.arange(steps * refine + 1)
    fe = simulate_moving_load_fe(track, load_history(t_fe, f_hz), X0 + SPEED * t_fe, dt=dt_fe,
                                 observers=tuple(observers), per_bay=per_bay)
    rows = slice(refine, None, refine)
    if not np.allclose(fe["t"][rows], dt * np.arange(1, steps + 1), rtol=0, atol=1e-6 * dt_fe):
        raise RuntimeError(f"the FE model's rows at dt / {refine} are not at the kernels' times k dt (dt = {dt:g} s)")
    observed = {quantity: fe[f"{quantity}_obs"] for quantity in QUANTITIES}
    if refine > 1:
        anti_alias = butter(8, ANTI_ALIAS / (2 * dt), fs=1 / dt_fe, output="sos")
        observed = {quantity: sosfiltfilt(anti_alias, values, axis=0) for quantity, values in observed.items()}
    return {quantity: values[rows] for quantity, values in observed.items()}


def direct_run(track, observers: np.ndarray, force: np.ndarray, position: np.ndarray, dt: float, f_max: float) -> dict:
    """w (m), v, a at the observers from eq. (6) summed directly over the band f_max (Hz), at the times of force and
    position, from rest; v and a its samples' lag derivatives (kernel_build's rule: a repeated last sample takes the
    static remainder it puts there)."""
    w = moving_load_response(track, observers, np.concatenate([[0.0], force]),
                             np.concatenate([position[:1] - SPEED * dt, position]), dt, band=Band(f_max))[1:]
    v = _lag_derivative(np.vstack([w, w[-1:]]), dt, 3)[:-1]
    return {"w": w, "v": v, "a": _lag_derivative(np.vstack([v, v[-1:]]), dt, 3)[:-1]}


def main(argv: list[str] | None = None) -> None:
    args = arguments(__doc__.splitlines()[0], argv, observers=True)
    try:
        settings = KernelSettings(dt=args.dt, near_f_max=args.near_f_max)
    except ValueError as error:
        raise SystemExit(f"bench_observers.py: error: {error}") from None
    track = paper_track()
    kernels = quantity_kernels(QUANTITIES, args.cache_dir, settings)
    print(f"load {LOAD:g} N at {SPEED:g} m/s from x = {X0:g} m, dt = {settings.dt:g} s")
    observers, names = np.array([0.0, track.d / 4]), ("midspan", "quarter span")
    dt, refine = settings.dt, args.fe_refine
    steps = int(round(args.duration / dt))
    t = dt * np.arange(1, steps + 1)
    position = X0 + SPEED * t
    fine, edge = 2 * args.per_bay, int(round(EDGE / dt))
    converged = f"FE {fine} at dt/{refine}"
    extra = (f" raw, {converged} | low-passed, {converged} | FE {fine}: dt vs dt/{refine} low-passed |"
             if refine > 1 else "")
    print(f"| load | observer | quantity | FE peak | raw error / peak | low-passed (2 kHz) | low-passed, FE {fine} | "
          f"FE {args.per_bay} vs {fine} raw | FE low-passed |{extra}")
    print("|" + "---|" * (9 + 3 * (refine > 1)))
    for f_hz in (float(f) for f in args.frequencies.split(",")):
        force = load_history(t, f_hz)
        ours = kernel_run(kernels, observers, force, position, args.method)
        if args.direct:
            ours.update(direct_run(track, observers, force, position, dt, args.direct))
        fe, finer = (fe_run(track, observers, f_hz, dt, steps, n) for n in (args.per_bay, fine))
        best = fe_run(track, observers, f_hz, dt, steps, fine, refine) if refine > 1 else None
        for k, name in enumerate(names):
            for quantity in QUANTITIES:
                at = slice(k, k + 1)
                ref, mine = fe[quantity][:, at], ours[quantity][:, at]
                figures = [*errors(mine, ref, dt, edge), errors(mine, finer[quantity][:, at], dt, edge)[1],
                           *errors(ref, finer[quantity][:, at], dt, edge)]
                if best is not None:
                    figures += [*errors(mine, best[quantity][:, at], dt, edge),
                                errors(finer[quantity][:, at], best[quantity][:, at], dt, edge)[1]]
                label = f"{f_hz:g} Hz" if f_hz else "constant"
                print(f"| {label} | {name} | {quantity} | {np.abs(ref).max():.4g} {UNITS[quantity]} | "
                      + " | ".join(f"{100 * figure:.3f} %" for figure in figures) + " |", flush=True)


if __name__ == "__main__":
    main()
