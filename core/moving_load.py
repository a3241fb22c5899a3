"""Offline response of the rail at fixed receivers to moving forces of any history (paper eq. 6).

    w(x, t) = sum_j int_0^t g(x, xi_j(tau), t - tau) P_j(tau) d tau

with g the band-limited temporal Green's function (see :mod:`railgreen.green`). Samples are
t_n = n dt, n = 0..nt-1, and the rail is at rest before t = 0 (the paper's initial condition).

Quadrature in tau (documented, because g(x, x, 0+) != 0 makes it matter at the 2 % level): the
trapezoidal rule, second order in dt: the samples are weighted dt * (1/2, 1, ..., 1, 1/2).
The frequency sum is done first and the tau sum as a running (cumulative) sum, so the cost is
O(nf * nt) per receiver, with no truncation of the Green's function's memory.
"""

from __future__ import annotations

import numpy as np

from .green import Band, receptance_with_static
from .track import TrackParameters

_CHUNK_ELEMENTS = 3_000_000


def _as_histories(values: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    arr = arr[None, :] if arr.ndim == 1 else arr
    if arr.ndim != 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, shaped (n_forces, nt) or (nt,)")
    return arr


def moving_load_response(track: TrackParameters, receivers: np.ndarray | float, forces: np.ndarray,
                         paths: np.ndarray, dt: float, band: Band = Band(),
                         n_sleepers: int | None = None, progress: bool = False) -> np.ndarray:
    """Rail displacement (nt, n_receivers), m, at fixed receivers x (m) under moving forces.

    forces: P_j(t_n), N, positive down, shaped (n_forces, nt) or (nt,); paths: xi_j(t_n), m, same shape;
    dt: sample interval, s. Returns w(x, t_n), positive down.
    """
    receivers = np.atleast_1d(np.asarray(receivers, dtype=float))
    forces, paths = _as_histories(forces, "forces"), _as_histories(paths, "paths")
    if forces.shape != paths.shape:
        raise ValueError(f"forces {forces.shape} and paths {paths.shape} must have the same shape")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    nt = forces.shape[1]
    tau = dt * np.arange(nt)
    f_all, c_all = band.frequencies, band.weights
    chunk = max(1, _CHUNK_ELEMENTS // (receivers.size * nt))
    starts = range(0, f_all.size, chunk)
    if progress:
        from tqdm import tqdm

        starts = tqdm(starts, desc="moving load", unit="chunk")
    w = np.zeros((nt, receivers.size))
    for start in starts:
        f, c = f_all[start:start + chunk], c_all[start:start + chunk]
        phase = np.exp(-2j * np.pi * f[:, None] * tau[None, :])  # (nf, nt)
        running = np.zeros((f.size, receivers.size, nt), complex)
        for force, path in zip(forces, paths):
            positions, index = np.unique(path, return_inverse=True)  # a standing force needs one position
            rec = receptance_with_static(track, receivers, positions, f, n_sleepers).real[..., index]
            samples = dt * force[None, None, :] * rec * phase[:, None, :]
            running += np.cumsum(samples, axis=-1) - 0.5 * (samples + samples[..., :1])
        w += np.einsum("f,frn->nr", c, (running * np.conj(phase)[:, None, :]).real)
    w[0] = 0.0
    return w


def moving_receiver_response(track: TrackParameters, receiver_path: np.ndarray, forces: np.ndarray,
                             paths: np.ndarray, dt: float, samples: np.ndarray, band: Band = Band(),
                             n_sleepers: int | None = None) -> np.ndarray:
    """Rail displacement (len(samples),), m, at a moving receiver x(t_n) (e.g. a wheel's contact point).

    receiver_path: x(t_n), m, shaped (nt,); forces, paths as in :func:`moving_load_response`;
    samples: indices n at which to evaluate (each costs one receptance row over the whole history).
    """
    forces, paths = _as_histories(forces, "forces"), _as_histories(paths, "paths")
    receiver_path = np.asarray(receiver_path, dtype=float)
    if forces.shape != paths.shape or receiver_path.shape != forces.shape[1:]:
        raise ValueError("receiver_path, forces and paths must share the time axis")
    f, c = band.frequencies, band.weights
    out = np.zeros(len(samples))
    for i, n in enumerate(np.asarray(samples, dtype=int)):
        if n == 0:
            continue  # no history yet: w(t_0) = 0
        tau = dt * np.arange(n + 1)
        weights = np.full(n + 1, dt)
        weights[[0, -1]] *= 0.5
        phase = np.cos(2 * np.pi * f[:, None] * (tau[-1] - tau)[None, :])  # (nf, n+1)
        for force, path in zip(forces, paths):
            positions, index = np.unique(path[: n + 1], return_inverse=True)
            rec = receptance_with_static(track, receiver_path[n], positions, f, n_sleepers)[:, 0].real[:, index]
            out[i] += np.einsum("f,fk,fk,k->", c, rec, phase, weights * force[: n + 1])
    return out
