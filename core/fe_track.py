"""An independent finite-element model of the same track (frequency domain), for verification only.

A finite rail (free ends) of n_bays * d, meshed with 2-node Timoshenko elements (linear v and
theta, one-point shear integration, consistent translational and rotary mass) and 2-node bars for u.
Each sleeper node carries three sleeper DOFs coupled through the paper's appendix matrices A, B,
C, D typed here literally (not railgreen.supports), in the assembled form

    [K_rail - w^2 M_rail - A, -B; -D, C] [q; q_s] = [f; 0].

The element converges as O(h^2); :func:`fe_receptance` returns the Richardson extrapolation of two
meshes, which removes the leading error term. :func:`fe_moment` gives the rail's bending moment of an element.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from railgreen.track import TrackParameters


def appendix_matrices(t: TrackParameters, omega: float) -> tuple[np.ndarray, ...]:
    """A, B, C, D of the paper's appendix at angular frequency omega (d/dt -> j omega)."""
    s = 1j * omega
    kx, kz, ka = t.k_rx + s * t.c_rx, t.k_rz + s * t.c_rz, t.k_ra + s * t.c_ra
    a = np.array([[-kx, 0, t.h * kx], [0, -kz, 0], [t.h * kx, 0, -(t.c_ra + t.h**2 * t.c_rx) * s - t.k_ra - t.h**2 * t.k_rx]])
    b = np.array([[kx, 0, t.h1 * kx], [0, kz, 0], [-t.h * kx, 0, (t.c_ra - t.h * t.h1 * t.c_rx) * s + t.k_ra - t.h * t.h1 * t.k_rx]])
    c_sx, c_sz = t.c_rx + t.c_bx, t.c_rz + t.c_bz
    c_sa = t.c_ra + t.h1**2 * t.c_rx + t.h2**2 * t.c_bx
    k_sx, k_sz = t.k_rx + t.k_bx, t.k_rz + t.k_bz
    k_sa = t.k_ra + t.h1**2 * t.k_rx + t.h2**2 * t.k_bx
    dc, dk = t.h1 * t.c_rx - t.h2 * t.c_bx, t.h1 * t.k_rx - t.h2 * t.k_bx
    c = np.array([[t.M_s * s**2 + c_sx * s + k_sx, 0, dc * s + dk], [0, t.M_s * s**2 + c_sz * s + k_sz, 0],
                  [dc * s + dk, 0, t.I_s * s**2 + c_sa * s + k_sa]])
    dmat = np.array([[kx, 0, -t.h * kx], [0, kz, 0], [t.h1 * kx, 0, (t.c_ra - t.h * t.h1 * t.c_rx) * s + t.k_ra - t.h * t.h1 * t.k_rx]])
    return a, b, c, dmat


def _rail_matrices(t: TrackParameters, n_nodes: int, h: float) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Global rail stiffness and mass over nodal DOFs (u, v, theta)."""
    link = np.array([[1.0, -1.0], [-1.0, 1.0]])
    lumped = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6
    shear_row = np.array([-1 / h, -0.5, 1 / h, -0.5])  # (v1, th1, v2, th2) -> v' - theta_mid
    k_e = np.zeros((6, 6))
    m_e = np.zeros((6, 6))
    u_idx, vt_idx, th_idx, v_idx = [0, 3], [1, 2, 4, 5], [2, 5], [1, 4]
    k_e[np.ix_(u_idx, u_idx)] += t.E * t.S / h * link
    k_e[np.ix_(th_idx, th_idx)] += t.E * t.I / h * link
    k_e[np.ix_(vt_idx, vt_idx)] += t.shear_stiffness * h * np.outer(shear_row, shear_row)
    m_e[np.ix_(u_idx, u_idx)] += t.m * h * lumped
    m_e[np.ix_(v_idx, v_idx)] += t.m * h * lumped
    m_e[np.ix_(th_idx, th_idx)] += t.rho * t.I * h * lumped
    n_el = n_nodes - 1
    dofs = 3 * np.arange(n_el)[:, None] + np.arange(6)[None, :]
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    shape = (3 * n_nodes, 3 * n_nodes)
    k = sp.coo_matrix((np.tile(k_e.ravel(), n_el), (rows, cols)), shape=shape).tocsr()
    m = sp.coo_matrix((np.tile(m_e.ravel(), n_el), (rows, cols)), shape=shape).tocsr()
    return k, m


def _fe_solutions(t: TrackParameters, xi: float, f_hz: np.ndarray, n_bays: int, per_bay: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Mesh nodes (m) and the nodal solutions (nf, 3 nodes) of the rail's (u, v, theta) for a unit force at node xi."""
    h = t.d / per_bay
    n_nodes = n_bays * per_bay + 1
    nodes = -n_bays * t.d / 2 + h * np.arange(n_nodes)
    sleeper_nodes = per_bay // 2 + per_bay * np.arange(n_bays)
    k_rail, m_rail = _rail_matrices(t, n_nodes, h)
    n_rail = 3 * n_nodes
    n_total = n_rail + 3 * n_bays
    node_s = int(np.argmin(np.abs(nodes - xi)))
    if not np.isclose(nodes[node_s], xi):
        raise ValueError(f"xi = {xi} m must be a mesh node (nodes every {h:g} m from {nodes[0]:g} m)")
    out = np.empty((f_hz.size, n_rail), complex)
    for n, f in enumerate(f_hz):
        omega = 2 * np.pi * f
        a, b, c, dmat = appendix_matrices(t, omega)
        rows, cols, vals = [], [], []
        for i, node in enumerate(sleeper_nodes):
            rail = 3 * node + np.arange(3)
            sleeper = n_rail + 3 * i + np.arange(3)
            for blk, r_idx, c_idx in ((-a, rail, rail), (-b, rail, sleeper), (-dmat, sleeper, rail), (c, sleeper, sleeper)):
                rows.append(np.repeat(r_idx, 3))
                cols.append(np.tile(c_idx, 3))
                vals.append(blk.ravel())
        supports = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                 shape=(n_total, n_total))
        rail = sp.block_diag([k_rail - omega**2 * m_rail, sp.csr_matrix((3 * n_bays, 3 * n_bays))])
        system = (rail + supports).tocsc().astype(complex)
        load = np.zeros(n_total, complex)
        load[3 * node_s + 1] = 1.0
        out[n] = spla.spsolve(system, load)[:n_rail]
    return nodes, out


def _fe_single(t: TrackParameters, x: float, xi: float, f_hz: np.ndarray, n_bays: int, per_bay: int) -> np.ndarray:
    nodes, solutions = _fe_solutions(t, xi, f_hz, n_bays, per_bay)
    node_r = int(np.argmin(np.abs(nodes - x)))
    if not np.isclose(nodes[node_r], x):
        raise ValueError("x and xi must be mesh nodes")
    return solutions[:, 3 * node_r + 1]


def fe_moment(t: TrackParameters, x: float, xi: float, f_hz: np.ndarray, n_bays: int = 80,
              per_bay: int = 64) -> np.ndarray:
    """The rail's sagging bending moment (N m/N) at the midpoint x of an element for a unit force at the node xi:
    the element's -E I (theta_2 - theta_1) / h (constant over a linear-theta element; O(h^2) at its midpoint, also
    beside a kink at a node). f_hz >= 0 (0: statics). No extrapolation: the midpoints move with the mesh."""
    nodes, solutions = _fe_solutions(t, xi, np.asarray(f_hz, dtype=float), n_bays, per_bay)
    h = nodes[1] - nodes[0]
    element = int(np.floor((x - nodes[0]) / h))
    if not (0 <= element < nodes.size - 1 and np.isclose(nodes[element] + h / 2, x)):
        raise ValueError(f"x = {x} m must be an element midpoint (elements of {h:g} m from {nodes[0]:g} m)")
    theta = solutions[:, 3 * element + 2], solutions[:, 3 * element + 5]
    return -t.bending_stiffness * (theta[1] - theta[0]) / h


def fe_receptance(t: TrackParameters, x: float, xi: float, f_hz: np.ndarray, n_bays: int = 80,
                  per_bay: int = 16) -> np.ndarray:
    """Vertical receptance (m/N) at x due to xi; Richardson-extrapolated from per_bay and 2 * per_bay."""
    coarse = _fe_single(t, x, xi, f_hz, n_bays, per_bay)
    fine = _fe_single(t, x, xi, f_hz, n_bays, 2 * per_bay)
    return (4 * fine - coarse) / 3
