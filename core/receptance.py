"""Receptance of the discretely supported rail: vertical displacement at x per unit vertical force at xi.

Sleepers stand at s_k = (k + 1/2) d (the origin O is midway between two sleepers). Two methods:

* ``n_sleepers=None`` (default): the **infinite periodic track**, exact. Waves of the free rail are
  scattered by each support (a point force -K q); a semi-infinite chain of (sleeper + bay) cells has
  a reflection matrix R found by doubling the cell with Redheffer star products until the
  transmission through 2^n cells vanishes (|t| < 1e-13). The source bay is then solved exactly and
  other bays follow by the Bloch transfer of one cell. No truncation, no integration over
  wavenumber; all matrices involved are bounded (propagators |exp(-j k L)| <= 1).
* ``n_sleepers=N``: the paper's truncated sector (eqs. 23-24): N supports on an otherwise free
  infinite rail, solved densely (3N x 3N per frequency). Note the sign: the support reactions are
  -K q, so the system is (E + Gamma K) q = P, with a plus on the diagonal blocks' off-diagonals too
  (the paper's eq. 24 prints them inconsistently with its eq. 23).

Frequencies are in Hz at this interface (f > 0; see :func:`static_receptance` for f -> 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .free_rail import (V, FreeRailWaves, check_response, free_rail_waves, receptance_from_waves, response_from_waves,
                        response_row)
from .supports import support_stiffness
from .track import TrackParameters

#: transmission through a doubled block below which the semi-infinite reflection is converged
TRANSMISSION_TOL = 1e-13
#: 2^40 ~ 1e12 cells: a wave not attenuated over that is not attenuated (and rounding would fake it beyond)
MAX_DOUBLINGS = 40
#: frequency used for the static limit, Hz (dynamic correction ~ (f / 148 Hz)^2 ~ 5e-9 for the paper track)
STATIC_HZ = 0.01
_CHUNK_ELEMENTS = 4_000_000


class PeriodicConvergenceError(RuntimeError):
    """The periodic track does not attenuate waves (no damping in a pass band): no unique response."""


@dataclass(frozen=True)
class Scattering:
    """Two-port wave scattering matrices (nf, 3, 3): [b_left, a_right] = [[r_p, t_m], [t_p, r_m]] [a_left, b_right].

    r_p reflects right-going waves arriving at the left port, r_m left-going waves arriving at the
    right port; t_p, t_m transmit to the right and to the left. Amplitudes are in metres.
    """

    t_p: np.ndarray
    r_p: np.ndarray
    t_m: np.ndarray
    r_m: np.ndarray

    def star(self, right: Scattering) -> Scattering:
        """Redheffer star product: this element followed (to the right) by ``right``."""
        eye = np.eye(3)
        inner_p = np.linalg.inv(eye - self.r_m @ right.r_p)
        inner_m = np.linalg.inv(eye - right.r_p @ self.r_m)
        return Scattering(
            t_p=right.t_p @ inner_p @ self.t_p,
            r_p=self.r_p + self.t_m @ right.r_p @ inner_p @ self.t_p,
            t_m=self.t_m @ inner_m @ right.t_m,
            r_m=right.r_m + right.t_p @ self.r_m @ inner_m @ right.t_m,
        )


@dataclass(frozen=True)
class PeriodicTrack:
    """Per-frequency wave description of the infinite periodic track (leading axis: frequency).

    reflection: R, right-going waves arriving at a sleeper -> left-going waves leaving it, for the
        semi-infinite track from that sleeper on (by mirror symmetry the same for the left side).
    transfer: T, right-going waves arriving at a sleeper -> right-going waves leaving it.
    """

    waves: FreeRailWaves
    spacing: float
    reflection: np.ndarray
    transfer: np.ndarray
    doublings: int

    @property
    def bay_propagator(self) -> np.ndarray:
        """E(d): (nf, 3)."""
        return np.exp(-1j * self.waves.k * self.spacing)

    @property
    def bloch_multipliers(self) -> np.ndarray:
        """Eigenvalues of E(d) T, the per-bay decay of the three Bloch waves: (nf, 3), |.| < 1."""
        return np.linalg.eigvals(self.bay_propagator[:, :, None] * self.transfer)


def sleeper_scattering(waves: FreeRailWaves, stiffness: np.ndarray) -> Scattering:
    """Scattering of free-rail waves by one support at a point (mirror-symmetric: t_p = t_m, r_p = r_m)."""
    shapes, excitation = waves.shapes, waves.excitation
    h0 = shapes @ excitation
    w = -stiffness @ np.linalg.inv(np.eye(3) + h0 @ stiffness)
    t = np.eye(3) + excitation @ w @ shapes
    mirror = np.diag([-1.0, 1.0, -1.0])
    r = excitation @ w @ (mirror @ shapes)
    return Scattering(t_p=t, r_p=r, t_m=t, r_m=r)


def periodic_track(track: TrackParameters, omega: np.ndarray) -> PeriodicTrack:
    """Reflection and transfer of the infinite periodic track at angular frequencies omega (rad/s > 0)."""
    waves = free_rail_waves(track, omega)
    sleeper = sleeper_scattering(waves, support_stiffness(track, omega))
    tau = np.exp(-1j * waves.k * track.d)[:, :, None]  # (nf, 3, 1): diag(E(d)) @ X == tau * X
    block = Scattering(t_p=tau * sleeper.t_p, r_p=sleeper.r_p, t_m=sleeper.t_m * tau.transpose(0, 2, 1),
                       r_m=tau * sleeper.r_m * tau.transpose(0, 2, 1))
    for doublings in range(1, MAX_DOUBLINGS + 1):
        block = block.star(block)
        leak = np.max(np.abs(block.t_p), axis=(1, 2))
        if np.all(leak < TRANSMISSION_TOL):
            break
    else:
        bad = np.asarray(omega)[leak >= TRANSMISSION_TOL] / (2 * np.pi)
        raise PeriodicConvergenceError(
            f"waves are not attenuated along the track at {bad.size} frequencies (e.g. {bad[0]:.6g} Hz): "
            "the infinite periodic track needs some pad or ballast damping"
        )
    reflection = block.r_p
    transfer = np.linalg.solve(np.eye(3) - sleeper.r_m @ (tau * reflection * tau.transpose(0, 2, 1)), sleeper.t_p)
    return PeriodicTrack(waves, track.d, reflection, transfer, doublings)


def _bay_coordinates(points: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Bay index b (bay b spans [(b - 1/2) d, (b + 1/2) d)) and local coordinate from its left sleeper."""
    bay = np.floor(points / d + 0.5).astype(int)
    return bay, points - (bay - 0.5) * d


def _contiguous_groups(bays: np.ndarray) -> list[tuple[int, slice]]:
    """(bay, slice) runs of a sorted bay-index array."""
    edges = np.flatnonzero(np.diff(bays)) + 1
    bounds = np.concatenate([[0], edges, [bays.size]])
    return [(int(bays[a]), slice(a, b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _periodic_sorted(pt: PeriodicTrack, x: np.ndarray, xi: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Infinite-track receptance (nf, nx, nxi) for x and xi sorted by bay; row: what each wave gives at a receiver
    (free_rail.response_row, (nf, 3))."""
    d, waves = pt.spacing, pt.waves
    bay_r, y = _bay_coordinates(x, d)
    bay_s, p = _bay_coordinates(xi, d)
    g = waves.excitation[:, None, :, V]  # (nf, 1, 3): waves sent each way by a unit vertical force
    tau_d = pt.bay_propagator[:, None, :]  # (nf, 1, 3)
    tau_p = waves.propagator(p)  # (nf, ns, 3)
    tau_q = tau_d / tau_p  # E(d - p), products keep relative precision
    refl, transfer = pt.reflection, pt.transfer
    refl_tau = refl * tau_d  # R E(d)
    # source bay: (I - R E R E) a0 = R E R E(q) g + R E(p) g;  b1 = R (E a0 + E(q) g)
    lhs = np.eye(3) - refl_tau @ refl_tau
    solve = np.linalg.inv(lhs)
    a0 = (tau_q * g) @ np.swapaxes(solve @ refl_tau @ refl, 1, 2) + (tau_p * g) @ np.swapaxes(solve @ refl, 1, 2)
    # a0: (nf, ns, 3), right-going waves leaving the source bay's left sleeper
    b1 = (tau_d * a0 + tau_q * g) @ np.swapaxes(refl, 1, 2)  # left-going, leaving the right sleeper
    shape_r = row[:, None, :]  # (nf, 1, 3): the response to each wave (mirror-invariant)

    def bay_row(local: np.ndarray) -> np.ndarray:
        """Psi(y) T: the response at distance y from the bay's sleeper nearer the source per arriving amplitude."""
        psi = shape_r * waves.propagator(local) + (shape_r * waves.propagator(d - local)) @ refl_tau
        return psi @ transfer

    rows = {1: bay_row(y), -1: bay_row(d - y)}
    # amplitudes arriving at the source bay's right (+1) and left (-1) sleeper
    arriving = {1: tau_d * a0 + tau_q * g, -1: tau_d * b1 + tau_p * g}
    step = tau_d.transpose(0, 2, 1) * transfer  # E(d) T: one bay further
    n_max = int(np.max(np.abs(bay_r[:, None] - bay_s[None, :]), initial=0))
    powers = [np.broadcast_to(np.eye(3), step.shape)]
    for _ in range(1, n_max):
        powers.append(step @ powers[-1])

    out = np.empty((waves.k.shape[0], x.size, xi.size), complex)
    for bay_a, rec in _contiguous_groups(bay_r):
        for bay_b, src in _contiguous_groups(bay_s):
            n = bay_a - bay_b
            if n == 0:
                out[:, rec, src] = _source_bay_block(waves, d, y[rec], p[src], a0[:, src], b1[:, src],
                                                     tau_p[:, src], tau_q[:, src], g, shape_r)
            else:
                side = 1 if n > 0 else -1
                left = rows[side][:, rec] @ powers[abs(n) - 1]
                out[:, rec, src] = left @ np.swapaxes(arriving[side][:, src], 1, 2)
    return out


def _source_bay_block(waves: FreeRailWaves, d: float, y: np.ndarray, p: np.ndarray, a0: np.ndarray,
                      b1: np.ndarray, tau_p: np.ndarray, tau_q: np.ndarray, g: np.ndarray,
                      shape_r: np.ndarray) -> np.ndarray:
    """Receivers in the source's bay: direct and once-reflected waves, (nf, ny, np)."""
    below = (y[:, None] <= p[None, :])[None, :, :, None]
    gap = waves.propagator(np.abs(y[:, None] - p[None, :]))  # (nf, ny, np, 3)
    from_left = waves.propagator(y)[:, :, None, :]
    from_right = waves.propagator(d - y)[:, :, None, :]
    a0, b1 = a0[:, None], b1[:, None]
    right_going = np.where(below, from_left * a0, gap * (tau_p[:, None] * a0 + g[:, None]))
    left_going = np.where(below, gap * (tau_q[:, None] * b1 + g[:, None]), from_right * b1)
    return np.einsum("fija,fa->fij", right_going + left_going, shape_r[:, 0])


def _periodic_chunk(pt: PeriodicTrack, x: np.ndarray, xi: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Infinite-track receptance for one frequency chunk: (nf, nx, nxi), any point order."""
    order_r = np.argsort(np.floor(x / pt.spacing + 0.5), kind="stable")
    order_s = np.argsort(np.floor(xi / pt.spacing + 0.5), kind="stable")
    out = _periodic_sorted(pt, x[order_r], xi[order_s], row)
    if np.any(order_r != np.arange(x.size)):
        out[:, order_r] = out.copy()
    if np.any(order_s != np.arange(xi.size)):
        out[:, :, order_s] = out.copy()
    return out


def _truncated_chunk(track: TrackParameters, x: np.ndarray, xi: np.ndarray, omega: np.ndarray,
                     n_sleepers: int, response: str) -> np.ndarray:
    """Receptance with n_sleepers supports on a free infinite rail (paper eqs. 23-24): (nf, nx, nxi)."""
    waves = free_rail_waves(track, omega)
    stiffness = support_stiffness(track, omega)
    s = (np.arange(n_sleepers) - n_sleepers // 2 + 0.5) * track.d
    nf, n = omega.size, n_sleepers
    h_ss = receptance_from_waves(waves, s[:, None] - s[None, :])  # (nf, n, n, 3, 3)
    system = h_ss @ stiffness[:, None, None]
    system = system.transpose(0, 1, 3, 2, 4).reshape(nf, 3 * n, 3 * n) + np.eye(3 * n)
    load = receptance_from_waves(waves, s[:, None] - xi[None, :])[..., V]  # (nf, n, ns, 3)
    load = load.transpose(0, 1, 3, 2).reshape(nf, 3 * n, xi.size)
    q = np.linalg.solve(system, load).reshape(nf, n, 3, xi.size)
    reaction = np.einsum("fab,fnbs->fnas", stiffness, q)
    row = response_row(track, waves, response)
    h_rs = response_from_waves(waves, row, x[:, None] - s[None, :])  # (nf, nr, n, 3)
    direct = response_from_waves(waves, row, x[:, None] - xi[None, :])[..., V]
    return direct - np.einsum("frna,fnas->frs", h_rs, reaction)


def _as_points(values: np.ndarray | float, name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a 1-D array of finite positions in m")
    return arr


def vertical_receptance(track: TrackParameters, x: np.ndarray | float, xi: np.ndarray | float,
                        f_hz: np.ndarray | float, n_sleepers: int | None = None, response: str = "w") -> np.ndarray:
    """Rail vertical receptance R(x, xi, f), m/N: displacement at x (down) per unit downward force at xi.

    x: (nx,) receivers, m; xi: (nxi,) sources, m; f_hz: (nf,) frequencies, Hz, > 0.
    n_sleepers: None for the infinite periodic track (exact), or N for the paper's truncated sector.
    response: "w" the displacement (m/N); "M" the rail's bending moment -E I dtheta/dx at x (N m/N, sagging
    positive: free_rail.RESPONSES). The supports' point moments make M jump at a sleeper (0.7 % of the moment under
    a static load for the paper track): a receiver exactly at one reads the limit from either side, as rounding of
    x / d puts it in a bay.
    Returns (nf, nx, nxi) complex, time factor exp(j 2 pi f t).
    """
    check_response(response)
    x, xi = _as_points(x, "x"), _as_points(xi, "xi")
    f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f_hz.ndim != 1 or np.any(~np.isfinite(f_hz)) or np.any(f_hz <= 0):
        raise ValueError("f_hz must be a 1-D array of frequencies > 0 Hz (use static_receptance for f = 0)")
    if n_sleepers is not None and (int(n_sleepers) != n_sleepers or n_sleepers < 1):
        raise ValueError(f"n_sleepers must be a positive integer or None, got {n_sleepers!r}")
    omega = 2 * np.pi * f_hz
    per_freq = x.size * xi.size * 3 + (0 if n_sleepers is None else 9 * int(n_sleepers) ** 2)
    chunk = max(1, _CHUNK_ELEMENTS // per_freq)
    out = np.empty((omega.size, x.size, xi.size), complex)
    for start in range(0, omega.size, chunk):
        part = slice(start, start + chunk)
        if n_sleepers is None:
            pt = periodic_track(track, omega[part])
            out[part] = _periodic_chunk(pt, x, xi, response_row(track, pt.waves, response))
        else:
            out[part] = _truncated_chunk(track, x, xi, omega[part], int(n_sleepers), response)
    return out


def static_receptance(track: TrackParameters, x: np.ndarray | float, xi: np.ndarray | float,
                      n_sleepers: int | None = None, response: str = "w") -> np.ndarray:
    """Static vertical flexibility (m/N) or moment (N m/N, `response` "M"), (nx, nxi): the real part of the
    receptance at STATIC_HZ."""
    return vertical_receptance(track, x, xi, STATIC_HZ, n_sleepers, response)[0].real
