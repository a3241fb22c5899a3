"""Peer benchmark: the time-domain FE model a railway engineer would write, stepped with Newmark-beta.

    python benchmarks/fe_newmark.py

The mesh, elements and support matrices are those of ``tests/fe_track.py`` (imported, not copied):
a finite free-ended rail of 2-node Timoshenko elements plus bars, one 3-DOF semi-sleeper per bay
coupled by the appendix matrices A, B, C, D. K, C, M come from the assembled dynamic stiffness
Z(w) = K + j w C - w^2 M at w = 0 and w = w1 (real and imaginary parts separate the three) and are
checked at a third frequency. Each sleeper's DOFs follow its rail node, so the matrices are banded.
Newmark average acceleration (beta = 1/4, gamma = 1/2), constant dt, one banded Cholesky of
K + 2/dt C + 4/dt^2 M; a step is two sparse products and one banded back-substitution.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import cho_solve_banded, cholesky_banded

from railgreen.receptance import static_receptance
from railgreen.track import TrackParameters, default_track_path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import fe_track  # noqa: E402

#: frequencies (rad/s) separating K, C, M, and checking them (w1^2 M ~ K for the rail elements)
_W_SPLIT, _W_CHECK = 1.0e5, 2 * np.pi * 777.0


class _Mesh:
    """fe_track's mesh with interleaved DOFs: node j's (u, v, theta), then its sleeper's 3 DOFs if any."""

    def __init__(self, t: TrackParameters, n_bays: int, per_bay: int) -> None:
        if n_bays % 2 or per_bay % 2:
            raise ValueError("n_bays and per_bay must be even (x = 0 midway between sleepers, sleepers on nodes)")
        self.h = t.d / per_bay  # element length, m
        n_nodes = n_bays * per_bay + 1
        self.x0 = -n_bays * t.d / 2  # first node, m
        self.sleeper_nodes = per_bay // 2 + per_bay * np.arange(n_bays)
        width = np.full(n_nodes, 3)
        width[self.sleeper_nodes] = 6
        start = np.concatenate([[0], np.cumsum(width)[:-1]])
        self.rail = start[:, None] + np.arange(3)  # (n_nodes, 3) DOF numbers of u, v, theta
        self.sleeper = start[self.sleeper_nodes, None] + 3 + np.arange(3)  # (n_bays, 3)
        self.n_dof = int(width.sum())
        self.n_nodes, self.n_bays, self.per_bay = n_nodes, n_bays, per_bay

    def dynamic_stiffness(self, t: TrackParameters, omega: float) -> sp.csr_matrix:
        """Z(omega) of fe_track's [K_rail - w^2 M_rail - A, -B; -D, C] in this DOF order, N/m."""
        k_rail, m_rail = fe_track._rail_matrices(t, self.n_nodes, self.h)
        perm = sp.coo_matrix((np.ones(3 * self.n_nodes), (self.rail.ravel(), np.arange(3 * self.n_nodes))),
                             shape=(self.n_dof, 3 * self.n_nodes)).tocsr()
        a, b, c, d = fe_track.appendix_matrices(t, omega)
        rows, cols, vals = [], [], []
        for blk, r_idx, c_idx in ((-a, self.rail[self.sleeper_nodes], self.rail[self.sleeper_nodes]),
                                  (-b, self.rail[self.sleeper_nodes], self.sleeper),
                                  (-d, self.sleeper, self.rail[self.sleeper_nodes]), (c, self.sleeper, self.sleeper)):
            rows.append(np.repeat(r_idx, 3, axis=1).ravel())
            cols.append(np.tile(c_idx, (1, 3)).ravel())
            vals.append(np.tile(blk.ravel(), self.n_bays))
        supports = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                 shape=(self.n_dof, self.n_dof))
        return (perm @ (k_rail - omega**2 * m_rail) @ perm.T + supports).tocsr()

    def system_matrices(self, t: TrackParameters) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Stiffness K (N/m), damping C (N s/m) and mass M (kg), checked at a third frequency."""
        z0, z1 = self.dynamic_stiffness(t, 0.0), self.dynamic_stiffness(t, _W_SPLIT)
        k = z0.real
        c = z1.imag / _W_SPLIT
        m = (k - z1.real) / _W_SPLIT**2
        z = self.dynamic_stiffness(t, _W_CHECK)
        rel = abs(z - (k + 1j * _W_CHECK * c - _W_CHECK**2 * m)).max() / abs(z).max()
        assert rel < 1e-9, f"K + jwC - w^2 M differs from fe_track's assembly by {rel:.1e}"
        for name, mat in (("K", k), ("C", c), ("M", m)):
            assert abs(mat - mat.T).max() <= 1e-12 * abs(mat).max(), f"{name} is not symmetric"
            mat.eliminate_zeros()  # C keeps Z's whole pattern otherwise: 16x the products
        return k, c, m

    def load_shape(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """v DOFs (n, 2) of the element under each position (m) and their linear shape-function weights."""
        s = (np.asarray(positions, float) - self.x0) / self.h
        if np.any(s < 0) or np.any(s > self.n_nodes - 1):
            raise ValueError("load position off the rail")
        e = np.minimum(s.astype(int), self.n_nodes - 2)
        xi = s - e
        return self.rail[np.stack([e, e + 1], axis=1), 1], np.stack([1 - xi, xi], axis=1)


def _upper_band(a: sp.spmatrix) -> np.ndarray:
    """Symmetric sparse a in LAPACK upper banded storage ab[u + i - j, j] = a[i, j]."""
    a = sp.triu(a).tocoo()
    u = int((a.col - a.row).max())
    ab = np.zeros((u + 1, a.shape[0]))
    ab[u + a.row - a.col, a.col] = a.data
    return ab


class FeNewmark:
    """Newmark average-acceleration stepper of M a + C v + K u = f, from rest, constant dt (s)."""

    def __init__(self, mesh: _Mesh, k: sp.csr_matrix, c: sp.csr_matrix, m: sp.csr_matrix, dt: float) -> None:
        self.mesh, self.k, self.c, self.m, self.dt = mesh, k, c, m, dt
        self._a0, self._a1 = 4 / dt**2, 2 / dt
        band = _upper_band(k + self._a1 * c + self._a0 * m)
        self.bandwidth = band.shape[0] - 1  # super-diagonals
        self._chol = cholesky_banded(band)
        self.u, self.v, self.a = (np.zeros(mesh.n_dof) for _ in range(3))

    @property
    def n_dof(self) -> int:
        """Number of DOFs (rail u, v, theta per node + 3 per sleeper)."""
        return self.mesh.n_dof

    def _load(self, positions: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dofs, w = self.mesh.load_shape(positions)
        f = np.zeros(self.n_dof)
        np.add.at(f, dofs, w * np.asarray(forces, float)[:, None])
        return f, dofs, w

    def step(self, positions: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Advance dt under vertical point loads (N, along v) at positions (m); rail v (m) under each."""
        f, dofs, w = self._load(positions, forces)
        a0, a1 = self._a0, self._a1
        rhs = f + self.m @ (a0 * self.u + 2 * a1 * self.v + self.a) + self.c @ (a1 * self.u + self.v)
        u = cho_solve_banded((self._chol, False), rhs, check_finite=False)
        du = u - self.u
        self.a = a0 * du - 2 * a1 * self.v - self.a
        self.v = a1 * du - self.v
        self.u = u
        return (u[dofs] * w).sum(axis=1)

    def start_static(self, positions: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Restart at rest in static equilibrium K u = f under the loads (N at m); rail v (m) there."""
        f, dofs, w = self._load(positions, forces)
        self.u = cho_solve_banded((cholesky_banded(_upper_band(self.k)), False), f)
        self.v, self.a = np.zeros(self.n_dof), np.zeros(self.n_dof)
        return (self.u[dofs] * w).sum(axis=1)


def build_fe_newmark(track: TrackParameters, n_bays: int = 400, per_bay: int = 24, dt: float = 2.5e-5) -> FeNewmark:
    """Stepper on n_bays * d of rail, per_bay elements per bay (default 279 m, h = 29 mm, 30 003 DOFs)."""
    mesh = _Mesh(track, n_bays, per_bay)
    return FeNewmark(mesh, *mesh.system_matrices(track), dt)


def fe_newmark_us_per_step(track: TrackParameters, steps: int = 2000, dt: float = 2.5e-5, n_loads: int = 2,
                           speed: float = 40.0, spacing: float = 2.5) -> tuple[float, int]:
    """Microseconds per Newmark step for n_loads 100 kN loads spacing (m) apart moving at speed (m/s); DOFs.

    Starts from static equilibrium: from rest, the fronts of the solution underflow to subnormal
    floats for the first ~500 steps, which makes those steps 2-5x slower.
    """
    model = build_fe_newmark(track, dt=dt)
    start = -spacing * np.arange(n_loads) + spacing * (n_loads - 1) / 2
    forces = np.full(n_loads, 1e5)
    model.start_static(start, forces)
    warm = 20
    for n in range(warm):
        model.step(start + speed * dt * n, forces)
    t0 = time.perf_counter()
    for n in range(warm, warm + steps):
        model.step(start + speed * dt * n, forces)
    return (time.perf_counter() - t0) / steps * 1e6, model.n_dof


def main() -> None:
    track = TrackParameters.from_toml(default_track_path())
    model = build_fe_newmark(track)
    mesh = model.mesh
    print(f"mesh: {mesh.n_bays} bays x {mesh.per_bay} elements (h = {1e3 * mesh.h:.1f} mm), "
          f"rail {mesh.n_bays * track.d:.1f} m, free ends")
    print(f"DOFs {model.n_dof}, band: {model.bandwidth} super-diagonals (full width {2 * model.bandwidth + 1})")

    # the same mesh solved by fe_track itself at one frequency: checks the assembly and DOF order
    z = mesh.dynamic_stiffness(track, _W_CHECK).tocsc()
    load = np.zeros(mesh.n_dof, complex)
    load[mesh.rail[mesh.n_nodes // 2, 1]] = 1.0
    ours = spla.spsolve(z, load)[mesh.rail[mesh.n_nodes // 2, 1]]
    ref = fe_track._fe_single(track, 0.0, 0.0, np.array([_W_CHECK / (2 * np.pi)]), mesh.n_bays, mesh.per_bay)[0]
    rel = abs(ours - ref) / abs(ref)
    print(f"receptance at x = 0, {_W_CHECK / (2 * np.pi):.0f} Hz vs fe_track._fe_single: rel. diff {rel:.1e}")
    assert rel < 1e-9

    force, x = 1e5, 0.0
    ref_static = static_receptance(track, [x], [x])[0, 0] * force
    settle = 4000  # steps from rest under a suddenly applied standing load
    for _ in range(settle):
        stepped = model.step([x], [force])[0]
    static = model.start_static([x], [force])[0]
    print(f"100 kN at x = 0 (midspan): periodic static {1e3 * ref_static:.4f} mm, FE K u = f {1e3 * static:.4f} mm "
          f"({100 * (static / ref_static - 1):+.2f} %), Newmark after {1e3 * settle * model.dt:.0f} ms "
          f"{1e3 * stepped:.4f} mm ({100 * (stepped / ref_static - 1):+.2f} %)")
    assert abs(static / ref_static - 1) < 0.05 and abs(stepped / ref_static - 1) < 0.05

    us, n_dof = fe_newmark_us_per_step(track)
    print(f"Newmark step, {n_dof} DOFs, 2 loads at 40 m/s, dt = 25 us: {us:.0f} us/step "
          f"({us / (1e6 * model.dt):.0f} x slower than real time)")


if __name__ == "__main__":
    main()
