"""Time-domain finite-element model of the track, stepped with Newmark-beta: an independent reference.

The mesh, elements and support matrices are those of :mod:`railgreen.fe_track` (the paper's appendix typed
literally, not railgreen.supports): a finite free-ended rail of 2-node Timoshenko elements plus bars, one
3-DOF semi-sleeper per bay coupled by the appendix matrices A, B, C, D. K, C, M come from the assembled
dynamic stiffness Z(w) = K + j w C - w^2 M at w = 0 and w = w1 (real and imaginary parts separate the three)
and are checked at a third frequency. Each sleeper's DOFs follow its rail node, so the matrices are banded.
Newmark average acceleration (beta = 1/4, gamma = 1/2), constant dt, one banded Cholesky of
K + 2/dt C + 4/dt^2 M; a step is two sparse products and one banded back-substitution.

Local defects (:class:`railgreen.track.Defect`): a defective sleeper's support blocks are the appendix matrices of
its scaled parameters (``Defect.support``). A hanging sleeper (a gap) has its vertical ballast left out of K and C;
its unilateral force, max(0, k_bz (z - gap) + c_bz dz/dt) while z > gap (the damper's force at re-contact: the
impact), is an external force on its z DOF solved at every step: the step's z and Newmark-consistent dz/dt are
affine in it, so it is the root of a monotone piecewise-linear scalar equation, iterated with the contact forces.

Nothing here uses the Green's-function kernel: this is what railgreen's kernel and FMUs are checked against.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, cholesky_banded

from . import fe_track
from .contact import Roughness, contact_forces
from .coupled import HalfBogie, HalfBogieNewmark, record_step, start_record
from .track import Defect, TrackParameters, sleeper_positions

#: the law of a step's contact forces: (w_free (n,), G (n, n)) -> F (n,) N, with the rail's v under the contacts
#: w = w_free + G F (m) at the step's end
ContactLaw = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: frequencies (rad/s) separating K, C, M, and checking them (w1^2 M ~ K for the rail elements)
_W_SPLIT, W_CHECK = 1.0e5, 2 * np.pi * 777.0


class FeMesh:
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

    def sleeper_indices(self, positions: Sequence[float]) -> np.ndarray:
        """Indices of the sleepers at these positions (m, each (k + 1/2) d); ValueError naming the nearest sleepers
        of a position that is no sleeper's, or a sleeper off this rail."""
        spacing = self.h * self.per_bay
        snapped = np.array(sleeper_positions(tuple(float(x) for x in positions), spacing))
        index = np.rint((snapped - self.x0) / spacing - 0.5).astype(int)
        for x, i in zip(snapped, index):
            if not 0 <= i < self.n_bays:
                raise ValueError(f"sleeper at {x:.6g} m is off the FE rail ({self.x0:.6g} m to {-self.x0:.6g} m)")
        return index

    def dynamic_stiffness(self, t: TrackParameters, omega: float,
                          supports: dict[int, TrackParameters] | None = None) -> sp.csr_matrix:
        """Z(omega) of fe_track's [K_rail - w^2 M_rail - A, -B; -D, C] in this DOF order, N/m; supports: the
        parameters of the sleepers (by index) whose support is not the track's."""
        k_rail, m_rail = fe_track._rail_matrices(t, self.n_nodes, self.h)
        perm = sp.coo_matrix((np.ones(3 * self.n_nodes), (self.rail.ravel(), np.arange(3 * self.n_nodes))),
                             shape=(self.n_dof, 3 * self.n_nodes)).tocsr()
        a, b, c, d = fe_track.appendix_matrices(t, omega)
        blocks = [np.tile(blk.ravel(), (self.n_bays, 1)) for blk in (-a, -b, -d, c)]  # (n_bays, 9) each
        for index, own in (supports or {}).items():
            a, b, c, d = fe_track.appendix_matrices(own, omega)
            for stack, blk in zip(blocks, (-a, -b, -d, c)):
                stack[index] = blk.ravel()
        rail, sleeper = self.rail[self.sleeper_nodes], self.sleeper
        rows, cols, vals = [], [], []
        for blk, (r_idx, c_idx) in zip(blocks, ((rail, rail), (rail, sleeper), (sleeper, rail), (sleeper, sleeper))):
            rows.append(np.repeat(r_idx, 3, axis=1).ravel())
            cols.append(np.tile(c_idx, (1, 3)).ravel())
            vals.append(blk.ravel())
        support_matrix = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                       shape=(self.n_dof, self.n_dof))
        return (perm @ (k_rail - omega**2 * m_rail) @ perm.T + support_matrix).tocsr()

    def system_matrices(self, t: TrackParameters, supports: dict[int, TrackParameters] | None = None
                        ) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Stiffness K (N/m), damping C (N s/m) and mass M (kg), checked at a third frequency (supports: as
        :meth:`dynamic_stiffness`)."""
        z0, z1 = self.dynamic_stiffness(t, 0.0, supports), self.dynamic_stiffness(t, _W_SPLIT, supports)
        k = z0.real
        c = z1.imag / _W_SPLIT
        m = (k - z1.real) / _W_SPLIT**2
        z = self.dynamic_stiffness(t, W_CHECK, supports)
        rel = abs(z - (k + 1j * W_CHECK * c - W_CHECK**2 * m)).max() / abs(z).max()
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


@dataclass(frozen=True)
class HangingSleeper:
    """A hanging sleeper's unilateral ballast on its z DOF: it carries max(0, stiffness (z - gap) + damping dz/dt)
    (N, pressing the ballast) while z > gap (m, down), else nothing; at re-contact the damper's force is the impact."""

    index: int  # the sleeper's index on the mesh
    dof: int  # its z DOF
    gap: float  # m
    stiffness: float  # N/m
    damping: float  # N s/m

    def force(self, z: float, vz: float) -> float:
        """The ballast force (N) at z (m) moving at vz (m/s)."""
        return max(0.0, self.stiffness * (z - self.gap) + self.damping * vz) if z > self.gap else 0.0

    def solve(self, z_unloaded: float, compliance: float, z_start: float, v_start: float, a1: float) -> float:
        """The step's ballast force P >= 0 (N) with P = force(z, dz) at z = z_unloaded - compliance P (m, compliance
        m/N > 0) and Newmark's dz = a1 (z - z_start) - v_start: the root of a monotone piecewise-linear equation; if
        the damper would push the sleeper back above the gap within the step, the force that stops it at the gap."""
        if z_unloaded <= self.gap:
            return 0.0
        pressing = self.force(z_unloaded, a1 * (z_unloaded - z_start) - v_start)
        if pressing == 0.0:
            return 0.0
        linear = pressing / (1.0 + (self.stiffness + a1 * self.damping) * compliance)
        return min(linear, (z_unloaded - self.gap) / compliance)


#: Gauss-Seidel iterations allowed for a step's contact and hanging-sleeper forces, and their tolerance (of the
#: largest force, or 1 N)
_MAX_ITERATIONS, _TOLERANCE = 100, 1e-12
#: the sleeper outputs, each (n,) per step: rail-seat force Q_pad (N, pressing the sleeper down), ballast force
#: Q_ballast (N, pressing the ballast), sleeper displacement z_sleeper (m, down)
SLEEPER_OUTPUTS = ("Q_pad", "Q_ballast", "z_sleeper")
OBSERVER_OUTPUTS = ("w_obs", "v_obs", "a_obs", "M_obs")  # simulate_moving_load_fe's outputs at the observers


def _no_contacts(w_free: np.ndarray, compliance: np.ndarray) -> np.ndarray:
    """The law of a step without unknown loads."""
    return np.zeros(0)


class FeNewmark:
    """Newmark average-acceleration stepper of M a + C v + K u = f (+ the hanging sleepers' ballast forces), from rest,
    constant dt (s). vertical (n_bays, 4): each sleeper's linear vertical k_rz, c_rz, k_bz, c_bz (SI; a hanging
    sleeper's k_bz, c_bz are 0: its ballast is one of hanging)."""

    def __init__(self, mesh: FeMesh, k: sp.csr_matrix, c: sp.csr_matrix, m: sp.csr_matrix, dt: float,
                 vertical: np.ndarray, hanging: tuple[HangingSleeper, ...] = (), bending_stiffness: float = 0.0) -> None:
        self.mesh, self.k, self.c, self.m, self.dt = mesh, k, c, m, dt
        self.bending_stiffness = bending_stiffness  # E I of the rail, N m2 (rail_moment)
        self.vertical, self.hanging = vertical, hanging
        self._a0, self._a1 = 4 / dt**2, 2 / dt
        band = _upper_band(k + self._a1 * c + self._a0 * m)
        self.bandwidth = band.shape[0] - 1  # super-diagonals
        self._chol = cholesky_banded(band)
        self.u, self.v, self.a = (np.zeros(mesh.n_dof) for _ in range(3))
        self._hanging_dofs = np.array([s.dof for s in hanging], dtype=int)
        unit = np.zeros((mesh.n_dof, len(hanging)))
        unit[self._hanging_dofs, np.arange(len(hanging))] = 1.0
        self._hanging_response = cho_solve_banded((self._chol, False), unit) if hanging else unit  # m/N, down
        self.ballast_forces = np.zeros(len(hanging))  # N, the hanging sleepers' at the last step
        self.iterations = 0  # the most Gauss-Seidel iterations a step's forces have needed

    @property
    def n_dof(self) -> int:
        """Number of DOFs (rail u, v, theta per node + 3 per sleeper)."""
        return self.mesh.n_dof

    def _load_matrix(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit point loads at positions (m) as columns (n_dof, n), their v DOFs (n, 2) and weights (n, 2)."""
        dofs, w = self.mesh.load_shape(positions)
        loads = np.zeros((self.n_dof, dofs.shape[0]))
        np.add.at(loads, (dofs, np.arange(dofs.shape[0])[:, None]), w)
        return loads, dofs, w

    def _load_vector(self, positions: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nodal loads (n_dof,) of point forces (N) at positions (m), their v DOFs (n, 2) and weights (n, 2):
        the steps with known forces need this vector alone (a quarter of the matrix's cost)."""
        dofs, w = self.mesh.load_shape(positions)
        loads = np.zeros(self.n_dof)
        np.add.at(loads, dofs, w * np.asarray(forces, float)[:, None])
        return loads, dofs, w

    def _history(self) -> np.ndarray:
        """The Newmark right-hand side of the next step without loads, N."""
        a0, a1 = self._a0, self._a1
        return self.m @ (a0 * self.u + 2 * a1 * self.v + self.a) + self.c @ (a1 * self.u + self.v)

    def _advance(self, u: np.ndarray) -> None:
        """Move the state on to the step's displacements u (m)."""
        du = u - self.u
        self.a = self._a0 * du - 2 * self._a1 * self.v - self.a
        self.v = self._a1 * du - self.v
        self.u = u

    def step(self, positions: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Advance dt under vertical point loads (N, along v) at positions (m); rail v (m) under each."""
        loads, dofs, w = self._load_vector(positions, forces)
        free = cho_solve_banded((self._chol, False), self._history() + loads, check_finite=False)
        self._take_step(free[:, None], np.zeros((0, 2), dtype=int), np.zeros((0, 2)), _no_contacts)
        return (self.u[dofs] * w).sum(axis=1)

    def contact_step(self, positions: np.ndarray, law: ContactLaw) -> tuple[np.ndarray, np.ndarray]:
        """Advance dt under point loads at positions (m) whose forces F (N, down) the law gives from the rail's
        affine response at the step's end, w = w_free + G F (:data:`ContactLaw`), solved with the hanging sleepers'
        forces; returns (F, the rail's v (m) under each)."""
        loads, dofs, w = self._load_matrix(positions)
        response = cho_solve_banded((self._chol, False), np.column_stack([self._history(), loads]),
                                    check_finite=False)
        forces = self._take_step(response, dofs, w, law)
        return forces, (self.u[dofs] * w).sum(axis=1)

    def _take_step(self, response: np.ndarray, dofs: np.ndarray, w: np.ndarray, law: ContactLaw) -> np.ndarray:
        """Solve the step's forces and advance: response (n_dof, 1 + n) is the step's u (m) without the unknown
        forces, then per unit load at the n positions (v DOFs and weights (n, 2)); returns the forces (N)."""
        at_loads = (response[dofs] * w[:, :, None]).sum(axis=1)  # (n, 1 + n): v under each load
        w_free, compliance = at_loads[:, 0], at_loads[:, 1:]
        if self.hanging:
            forces, self.ballast_forces = self._forces_with_hanging(response, dofs, w, law, w_free, compliance)
        else:
            forces = law(w_free, compliance)
            self.iterations = max(self.iterations, 1)
        u = response[:, 0] + response[:, 1:] @ forces if forces.size else response[:, 0]
        self._advance(u - self._hanging_response @ self.ballast_forces if self.hanging else u)
        return forces

    def _forces_with_hanging(self, response: np.ndarray, dofs: np.ndarray, w: np.ndarray, law: ContactLaw,
                             w_free: np.ndarray, compliance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The contact forces F and hanging sleepers' ballast forces P (N) of the step, block Gauss-Seidel (the
        law for F given P, then a sweep of the sleepers' scalar roots given F) until neither changes by more than
        the tolerance; ArithmeticError if they do not converge."""
        h = self._hanging_response  # (n_dof, m): u per unit load pressing each hanging sleeper down
        rail_per_ballast = (h[dofs] * w[:, :, None]).sum(axis=1)  # (n, m)
        sleeper_rows = response[self._hanging_dofs]  # (m, 1 + n): the sleepers' z without P
        sleeper_per_ballast = h[self._hanging_dofs]  # (m, m)
        z_start, v_start = self.u[self._hanging_dofs], self.v[self._hanging_dofs]
        ballast = self.ballast_forces.copy()
        forces = law(w_free - rail_per_ballast @ ballast, compliance)
        for iteration in range(1, _MAX_ITERATIONS + 1):
            before = np.concatenate([forces, ballast])
            z = sleeper_rows[:, 0] + sleeper_rows[:, 1:] @ forces
            for i, sleeper in enumerate(self.hanging):
                others = sleeper_per_ballast[i] @ ballast - sleeper_per_ballast[i, i] * ballast[i]
                ballast[i] = sleeper.solve(z[i] - others, sleeper_per_ballast[i, i], z_start[i], v_start[i], self._a1)
            forces = law(w_free - rail_per_ballast @ ballast, compliance)
            after = np.concatenate([forces, ballast])
            if np.max(np.abs(after - before)) <= _TOLERANCE * max(1.0, np.max(np.abs(after))):
                self.iterations = max(self.iterations, iteration)
                return forces, ballast
        raise ArithmeticError(f"the contact and hanging-sleeper forces did not converge in {_MAX_ITERATIONS} "
                              "iterations")

    def start_static(self, positions: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Restart at rest in static equilibrium K u = f under the loads (N at m), the hanging sleepers on their
        ballast where it carries them (active set); rail v (m) there."""
        loads, dofs, w = self._load_vector(positions, forces)
        gaps = np.array([s.gap for s in self.hanging])
        stiffness = np.array([s.stiffness for s in self.hanging])
        touching = np.ones(len(self.hanging), dtype=bool)
        for _ in range(2 * len(self.hanging) + 2):
            active = self._hanging_dofs[touching]
            springs = sp.coo_matrix((stiffness[touching], (active, active)), shape=self.k.shape)
            preload = np.zeros(self.n_dof)
            preload[active] = stiffness[touching] * gaps[touching]
            self.u = cho_solve_banded((cholesky_banded(_upper_band(self.k + springs)), False), loads + preload)
            z = self.u[self._hanging_dofs]
            if np.array_equal(z > gaps, touching):
                break
            touching = z > gaps
        else:
            raise ArithmeticError("the hanging sleepers' static contact did not settle")
        self.ballast_forces = np.where(touching, stiffness * (z - gaps), 0.0)
        self.v, self.a = np.zeros(self.n_dof), np.zeros(self.n_dof)
        return (self.u[dofs] * w).sum(axis=1)

    def rail_displacement(self, points: np.ndarray) -> np.ndarray:
        """The rail's v (m, down) at these points (m) now."""
        return self.rail_response(points, self.u)

    def rail_response(self, points: np.ndarray, field: np.ndarray) -> np.ndarray:
        """A nodal field's (u, v or a: m, m/s, m/s2) rail vertical DOF at these points (m), linear in the element."""
        dofs, w = self.mesh.load_shape(points)
        return (field[dofs] * w).sum(axis=1)

    def rail_moment(self, points: np.ndarray) -> np.ndarray:
        """The rail's sagging bending moment (N m) at these points (m) now: each element's -E I (theta_2 - theta_1) / h
        (constant over a linear-theta element, O(h^2) at its midpoint) at its midpoint, linear between midpoints (at a
        node the mean of its two elements': the central difference of theta). A kink of M (under a load, at a sleeper)
        is rounded over one element; M's jump at a sleeper (the support's point moment) is averaged there."""
        mesh, theta = self.mesh, self.u[self.mesh.rail[:, 2]]
        midpoints = mesh.x0 + mesh.h * (np.arange(mesh.n_nodes - 1) + 0.5)
        moments = -self.bending_stiffness * np.diff(theta) / mesh.h
        return np.interp(np.asarray(points, float), midpoints, moments)

    def sleeper_outputs(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """:data:`SLEEPER_OUTPUTS` of the sleepers with these indices now: the pad's and the ballast's Kelvin
        elements (a hanging sleeper's ballast: its solved force)."""
        mesh = self.mesh
        rail, sleeper = mesh.rail[mesh.sleeper_nodes[indices], 1], mesh.sleeper[indices, 1]
        k_rz, c_rz, k_bz, c_bz = self.vertical[indices].T
        w, z, vw, vz = self.u[rail], self.u[sleeper], self.v[rail], self.v[sleeper]
        ballast = k_bz * z + c_bz * vz
        for hanging, force in zip(self.hanging, self.ballast_forces):
            ballast[indices == hanging.index] += force
        return dict(zip(SLEEPER_OUTPUTS, (k_rz * (w - z) + c_rz * (vw - vz), ballast, z)))


def _defective_supports(track: TrackParameters, mesh: FeMesh, defects: Sequence[Defect]
                        ) -> tuple[dict[int, TrackParameters], tuple[HangingSleeper, ...], np.ndarray]:
    """Per defective sleeper (by index) its linear support's parameters (Defect.support; a hanging sleeper's without
    vertical ballast), the hanging sleepers, and every sleeper's linear vertical k_rz, c_rz, k_bz, c_bz (n_bays, 4)."""
    supports, hanging = {}, []
    vertical = np.tile([track.k_rz, track.c_rz, track.k_bz, track.c_bz], (mesh.n_bays, 1))
    for index, defect in zip(mesh.sleeper_indices([d.sleeper for d in defects]), defects):
        scaled = defect.support(track)
        if defect.gap is not None:
            dof = int(mesh.sleeper[index, 1])
            hanging.append(HangingSleeper(int(index), dof, defect.gap, scaled.k_bz, scaled.c_bz))
            scaled = dataclasses.replace(defect, ballast_factor=0.0).support(track)
        supports[int(index)] = scaled
        vertical[index] = scaled.k_rz, scaled.c_rz, scaled.k_bz, scaled.c_bz
    return supports, tuple(hanging), vertical


def build_fe_newmark(track: TrackParameters, n_bays: int = 400, per_bay: int = 24, dt: float = 2.5e-5,
                     defects: Sequence[Defect] = ()) -> FeNewmark:
    """Stepper on n_bays * d of rail, per_bay elements per bay (default 279 m, h = 29 mm, 30 003 DOFs), with these
    local defects of the sleepers' vertical support."""
    mesh = FeMesh(track, n_bays, per_bay)
    supports, hanging, vertical = _defective_supports(track, mesh, defects)
    return FeNewmark(mesh, *mesh.system_matrices(track, supports), dt, vertical, hanging, track.bending_stiffness)


def _record_sleepers(out: dict[str, np.ndarray], k: int, model: FeNewmark, indices: np.ndarray) -> None:
    """Row k of the sleeper outputs (out[name] arrays of (rows, len(indices)))."""
    for name, value in model.sleeper_outputs(indices).items():
        out[name][k] = value


def simulate_moving_load_fe(track: TrackParameters, forces: np.ndarray, positions: np.ndarray, dt: float = 2.5e-5,
                            defects: Sequence[Defect] = (), observers: Sequence[float] = (),
                            sleepers: Sequence[float] = (), n_bays: int = 120, per_bay: int = 64,
                            static_start: bool = False) -> dict[str, np.ndarray]:
    """Prescribed point loads on the FE track with defects: forces (N, down) and positions (m), (steps,) for one load
    or (steps, loads); row i is time i dt. Row 0 is the start: at rest, unloaded (forces[0] is then not applied:
    ramp a load up from 0), or with static_start in static equilibrium under forces[0] at positions[0]. Returns t (s),
    w (m, rail v under each load); at each observer (m) w_obs (m), v_obs (m/s) and a_obs (m/s2), Newmark's velocity
    and acceleration, M_obs (N m, :meth:`FeNewmark.rail_moment`); and per sleeper (positions (k + 1/2) d, m)
    :data:`SLEEPER_OUTPUTS`, each (steps, n)."""
    forces, positions = np.asarray(forces, float), np.asarray(positions, float)
    if forces.shape != positions.shape or forces.ndim not in (1, 2):
        raise ValueError(f"forces and positions must have one shape, (steps,) or (steps, loads): got {forces.shape} "
                         f"and {positions.shape}")
    forces, positions = forces.reshape(len(forces), -1), positions.reshape(len(positions), -1)
    model = build_fe_newmark(track, n_bays=n_bays, per_bay=per_bay, dt=dt, defects=defects)
    indices, points = model.mesh.sleeper_indices(sleepers), np.asarray(observers, float)
    steps = len(forces)
    out = {"t": dt * np.arange(steps), "w": np.zeros(forces.shape),
           **{name: np.zeros((steps, points.size)) for name in OBSERVER_OUTPUTS},
           **{name: np.zeros((steps, indices.size)) for name in SLEEPER_OUTPUTS}}
    if static_start:
        model.start_static(positions[0], forces[0])
    for i in range(steps):
        if i:
            model.step(positions[i], forces[i])
        out["w"][i] = model.rail_displacement(positions[i])
        out["w_obs"][i], out["v_obs"][i], out["a_obs"][i] = (model.rail_response(points, f)
                                                             for f in (model.u, model.v, model.a))
        out["M_obs"][i] = model.rail_moment(points)
        _record_sleepers(out, i, model, indices)
    return out


def hertz_law(base: np.ndarray, vehicle_compliance: np.ndarray, hertz_constant: float, guess: np.ndarray
              ) -> ContactLaw:
    """The contact law of Hertz contacts on a vehicle: F = C_H max(base - w_free - (vehicle_compliance + G) F, 0)^1.5
    (base: the wheels' free z + the contact offset + roughness, m; vehicle_compliance m/N; C_H N/m^1.5)."""
    return lambda w_free, compliance: contact_forces(base - w_free, vehicle_compliance + compliance, hertz_constant,
                                                     guess)


def simulate_vehicle_fe(track: TrackParameters, bogie: HalfBogie, duration: float, roughness: Roughness = Roughness(),
                        dt: float = 2.5e-5, n_bays: int = 120, per_bay: int = 64, defects: Sequence[Defect] = (),
                        sleepers: Sequence[float] = ()) -> dict[str, np.ndarray]:
    """The half bogie of :func:`railgreen.coupled.simulate_vehicle_monolithic` on this FE track instead of the
    kernel: vehicle, Hertz contacts, hanging sleepers and rail solved together at every step of dt (s), both Newmark's
    average acceleration (:meth:`FeNewmark.contact_step`). Starts at rest in static equilibrium under the static
    contact forces (the kernel's reference starts with the loads having moved for ever: compare after the start
    transient). n_bays * d of free-ended rail centred on x = 0, per_bay elements a bay, with these defects. Returns
    t (s), and per contact F (N), w (m), z (m), S (N), and per sleeper (positions (k + 1/2) d, m)
    :data:`SLEEPER_OUTPUTS`.

    Limit: the elements interpolate v linearly, so a stiff contact moving along the rail feels the mesh (its
    compliance varies within an element, an excitation at speed / element length): over broadband roughness at
    40 m/s the contact force of 64 elements a span differs by 7.8 % of its dynamic amplitude from that of 128 (32:
    16 %), and 128 elements are still 4.1 % from the kernel's solution (about first order in the element length). A converged stiff-contact reference needs a higher-order element;
    for prescribed forces (the bogie study) the mesh converges as the receptance does."""
    model = build_fe_newmark(track, n_bays=n_bays, per_bay=per_bay, dt=dt, defects=defects)
    indices = model.mesh.sleeper_indices(sleepers)
    n, p = int(round(duration / dt)), bogie.contact
    force = np.full(2, p.static_force)
    x = bogie.positions(0.0)
    w = model.start_static(x, force)
    offset = w + (force / p.hertz_constant) ** (2 / 3) - roughness(x)
    vehicle = HalfBogieNewmark(bogie, dt, -bogie.speed * roughness.slope(x))
    out = start_record(n, force, w, vehicle)
    out.update({name: np.zeros((n + 1, indices.size)) for name in SLEEPER_OUTPUTS})
    _record_sleepers(out, 0, model, indices)
    for k in range(1, n + 1):
        x = bogie.positions(k * dt)
        base = vehicle.predicted() + offset + roughness(x)
        force, w = model.contact_step(x, hertz_law(base, vehicle.coupling, p.hertz_constant, force))
        vehicle.finish(force)
        record_step(out, k, force, w, vehicle)
        _record_sleepers(out, k, model, indices)
    return out
