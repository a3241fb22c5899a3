"""Pad - semi-sleeper - ballast support: its dynamic stiffness at the rail, K(omega) (paper eqs. 16-17).

Derived from the kinematics of the appendix's elements rather than copied from its matrices:
rail section (u, v, theta), semi-sleeper (x_s, z_s, alpha) with the rail foot a distance h below the
rail's neutral axis, the sleeper top h1 above and the ballast contact h2 below the sleeper centroid.
A point at depth y (positive down) of a rotating section moves along the rail by -y * rotation, so

    pad, longitudinal:  e = (u - h theta) - (x_s + h1 alpha)
    pad, vertical:      e = v - z_s
    pad, rotational:    e = theta - alpha
    ballast, long.:     e = x_s - h2 alpha
    ballast, vertical:  e = z_s

each a Kelvin element (k + j omega c). Condensing the sleeper out gives the 3 x 3 force that the
support exerts against the rail displacement, K = K_rr - K_rs (K_ss - omega^2 M_s)^-1 K_sr; this is
-(A + B C^-1 D) in the paper's notation (A, B, C, D of its appendix agree with it term by term).
"""

from __future__ import annotations

import numpy as np

from .track import TrackParameters


def _elements(t: TrackParameters) -> list[tuple[np.ndarray, float, float]]:
    """(kinematic row over (u, v, theta, x_s, z_s, alpha), stiffness, damping) for each element."""
    return [
        (np.array([1.0, 0, -t.h, -1.0, 0, -t.h1]), t.k_rx, t.c_rx),
        (np.array([0, 1.0, 0, 0, -1.0, 0]), t.k_rz, t.c_rz),
        (np.array([0, 0, 1.0, 0, 0, -1.0]), t.k_ra, t.c_ra),
        (np.array([0, 0, 0, 1.0, 0, -t.h2]), t.k_bx, t.c_bx),
        (np.array([0, 0, 0, 0, 1.0, 0]), t.k_bz, t.c_bz),
    ]


def assembled_dynamic_stiffness(track: TrackParameters, omega: np.ndarray) -> np.ndarray:
    """6 x 6 dynamic stiffness of pad + sleeper + ballast over (u, v, theta, x_s, z_s, alpha): (nf, 6, 6)."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    total = np.zeros((omega.size, 6, 6), complex)
    for row, k, c in _elements(track):
        total += (k + 1j * omega[:, None, None] * c) * np.outer(row, row)
    inertia = np.array([0, 0, 0, track.M_s, track.M_s, track.I_s])
    total -= omega[:, None, None] ** 2 * np.diag(inertia)
    return total


def support_stiffness(track: TrackParameters, omega: np.ndarray) -> np.ndarray:
    """Dynamic stiffness K(omega) of one support seen by the rail at a sleeper, (nf, 3, 3) over (u, v, theta).

    Units: N/m on (u, v), N m/rad on theta, N/rad and N m/m off-diagonal; omega in rad/s (>= 0).
    """
    full = assembled_dynamic_stiffness(track, omega)
    k_rr, k_rs, k_sr, k_ss = full[:, :3, :3], full[:, :3, 3:], full[:, 3:, :3], full[:, 3:, 3:]
    return k_rr - k_rs @ np.linalg.solve(k_ss, k_sr)


def sleeper_transfer(track: TrackParameters, omega: np.ndarray) -> np.ndarray:
    """z_s / v: the sleeper's vertical displacement per rail displacement at its rail seat, (nf,), omega in rad/s.

    The vertical elements (pad e = v - z_s, ballast e = z_s) and the sleeper mass are a chain of their own: no other
    element moves z_s, so M_s z_s'' = pad force - ballast force whatever the rail's rotation and longitudinal motion."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    pad = track.k_rz + 1j * omega * track.c_rz
    ballast = track.k_bz + 1j * omega * track.c_bz
    return pad / (pad + ballast - omega**2 * track.M_s)


def sleeper_quantity_factor(track: TrackParameters, quantity: str, omega: np.ndarray) -> np.ndarray:
    """What a sleeper quantity is per rail displacement at the sleeper's rail seat, (nf,): z_s (m/m), the vertical
    pad force on the sleeper (N/m, positive down: the support's K_vv) or the ballast force (N/m, positive down)."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    transfer = sleeper_transfer(track, omega)
    if quantity == "z_sleeper":
        return transfer
    if quantity == "Q_pad":
        return (track.k_rz + 1j * omega * track.c_rz) * (1.0 - transfer)
    if quantity == "Q_ballast":
        return (track.k_bz + 1j * omega * track.c_bz) * transfer
    raise ValueError(f"not a sleeper quantity: {quantity!r}")
