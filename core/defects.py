"""Local defects of the sleepers' vertical support as corrections to the periodic kernel (numpy only, free of FMI).

The kernel is the periodic track's. A defective sleeper j (weaker pad or ballast, a void under it) supports the
rail with another force than the intact one would: the difference R_j = Q_intact - Q_defective (N, positive down)
is a force on the rail at the sleeper's seat, solved with the contacts at every kernel sample. Both Q come from the
vertical pad - sleeper - ballast chain (the vertical elements are a chain of their own, railgreen.supports), driven
by the rail's displacement w_j at the seat:

    M_s z'' = Q - B,   Q = k_pad (w - z) + c_pad (w' - z'),   B = k_b z + c_b z'  (intact; linear)
    hanging sleeper:   B = max(0, k_b (z - gap) + c_b z') while z > gap, else 0   (gap = 0: a ballast that cannot pull)

each integrated by Newmark's average acceleration, w' the second-order backward difference of the seat's samples
(as the kernels differentiate). At one sample each Q is affine in the new w_j (:meth:`SupportChain.affine`), so with
w = w_known + C0 F (contacts and defects together) the defects' forces are affine in the contacts' (:func:`eliminate`)
and the contact solve keeps its form; a hanging sleeper's ballast state (touching or not) is found by trying the
last one and switching where the result contradicts it. Two chains with equal parameters give R = 0 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

#: ballast-state switches tried per sample before the last consistent guess is kept (each a contact solve)
MAX_SWITCHES = 8


@dataclass(frozen=True)
class SupportParameters:
    """One sleeper's vertical chain (SI): pad stiffness and damping, sleeper mass, ballast stiffness and damping,
    and the gap under the sleeper (None: a linear ballast that also pulls)."""

    k_pad: float
    c_pad: float
    mass: float
    k_ballast: float
    c_ballast: float
    gap: float | None = None


@dataclass
class SupportChain:
    """The state of one chain: sleeper displacement (m), velocity, acceleration, the seat's last two displacements
    (m) and whether the ballast carries the sleeper (1.0 / 0.0)."""

    parameters: SupportParameters
    state: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))

    def touching(self) -> bool:
        return self.parameters.gap is None or self.state[5] == 1.0

    def affine(self, dt: float, touching: bool) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(alpha, beta, z, dz): the pad force on the rail's support at the new sample is alpha + beta w (N, w the
        seat's new displacement, m), and the sleeper's displacement and velocity there are z[0] + z[1] w,
        dz[0] + dz[1] w, with the ballast touching or not."""
        p, (z, vz, az, w1, w2, _) = self.parameters, self.state
        k_b, c_b = (p.k_ballast, p.c_ballast) if touching else (0.0, 0.0)
        lift = k_b * (p.gap or 0.0)  # the ballast's force k_b (z - gap) starts at z = gap
        rate, rate_known = 1.5 / dt, (-2.0 * w1 + 0.5 * w2) / dt  # w' = rate w + rate_known
        z_free, v_free = z + dt * vz + dt * dt / 4 * az, vz + dt / 2 * az
        effective = p.mass + (p.k_pad + k_b) * dt * dt / 4 + (p.c_pad + c_b) * dt / 2
        # M a = k_pad (w - z) + c_pad (w' - z') - k_b z - c_b z' + lift, with z = z_free + dt^2/4 a, z' = v_free + dt/2 a
        a = np.array([p.c_pad * rate_known - (p.k_pad + k_b) * z_free - (p.c_pad + c_b) * v_free + lift,
                      p.k_pad + p.c_pad * rate]) / effective
        z_new = np.array([z_free, 0.0]) + dt * dt / 4 * a
        v_new = np.array([v_free, 0.0]) + dt / 2 * a
        pad = (np.array([p.c_pad * rate_known, p.k_pad + p.c_pad * rate]) - p.k_pad * z_new - p.c_pad * v_new)
        return float(pad[0]), float(pad[1]), z_new, v_new

    def rest(self, w: float) -> None:
        """Static equilibrium under the seat displacement w (m): the ballast touching where w is past the gap."""
        p = self.parameters
        touching = p.gap is None or w > p.gap
        k_b = p.k_ballast if touching else 0.0
        z = (p.k_pad * w + k_b * (p.gap or 0.0)) / (p.k_pad + k_b)
        self.state = np.array([z, 0.0, 0.0, w, w, 1.0 if touching else 0.0])

    def static_pad_force(self) -> float:
        """The pad's force (N) of the state as if at rest: k_pad (w - z), with the seat's displacement w."""
        return self.parameters.k_pad * (self.state[3] - self.state[0])

    def ballast_force(self, z: float, vz: float, touching: bool) -> float:
        """B (N, positive pressing the ballast) at sleeper displacement z (m) and velocity vz (m/s)."""
        p = self.parameters
        if p.gap is None:
            return p.k_ballast * z + p.c_ballast * vz
        return max(0.0, p.k_ballast * (z - p.gap) + p.c_ballast * vz) if touching else 0.0

    def consistent(self, z: float, vz: float, touching: bool) -> bool:
        """Whether a hanging sleeper's assumed ballast state holds at the new sample (a linear one always does)."""
        p = self.parameters
        if p.gap is None:
            return True
        carried = z > p.gap and p.k_ballast * (z - p.gap) + p.c_ballast * vz > 0.0
        return carried == touching

    def commit(self, dt: float, w: float, touching: bool) -> tuple[float, float, float]:
        """Move to the new sample with seat displacement w (m); returns (pad force, ballast force, z): N, N, m."""
        alpha, beta, z, vz = self.affine(dt, touching)
        z_new, v_new, pad = z[0] + z[1] * w, vz[0] + vz[1] * w, alpha + beta * w
        a_new = (pad - self.ballast_force(z_new, v_new, touching)) / self.parameters.mass
        self.state = np.array([z_new, v_new, a_new, w, self.state[3], 1.0 if touching else 0.0])
        return pad, self.ballast_force(z_new, v_new, touching), z_new


@dataclass
class Defects:
    """The defective sleepers of a track: positions (m) and, per sleeper, the intact chain and the defective one."""

    positions: np.ndarray
    intact: list[SupportChain]
    defective: list[SupportChain]

    @classmethod
    def of(cls, positions: tuple[float, ...], intact: SupportParameters,
           defective: tuple[SupportParameters, ...]) -> Defects:
        return cls(np.array(positions, float), [SupportChain(intact) for _ in positions],
                   [SupportChain(p) for p in defective])

    @property
    def count(self) -> int:
        return self.positions.size

    def start(self, w_seat: np.ndarray) -> None:
        """Every chain at rest in static equilibrium under the seats' displacements (m). The streams start without
        the defects' forces: a start in equilibrium needs the contacts beyond the kernel's reach of every defect."""
        for chains in (self.intact, self.defective):
            for chain, w in zip(chains, w_seat):
                chain.rest(float(w))

    def start_mismatch(self) -> np.ndarray:
        """Per defect, the force (N) its support lacks at the start (intact minus defective pad force, at rest under
        the start's rail): the streams start without the defects' forces, so this is the start's departure from
        equilibrium (0 where the contacts start beyond the kernel's reach of the defect)."""
        return np.array([i.static_pad_force() - d.static_pad_force() for i, d in zip(self.intact, self.defective)])

    def guess(self) -> np.ndarray:
        """The ballast states to try first: the last sample's."""
        return np.array([chain.touching() for chain in self.defective])

    def affine(self, dt: float, touching: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a, b): R = a + b w_seat (N, N/m) per defect, R = Q_intact - Q_defective, for these ballast states."""
        terms = np.array([np.subtract(intact.affine(dt, True)[:2], defect.affine(dt, bool(state))[:2])
                          for intact, defect, state in zip(self.intact, self.defective, touching)])
        return terms[:, 0], terms[:, 1]

    def contradicted(self, dt: float, w_seat: np.ndarray, touching: np.ndarray) -> np.ndarray:
        """Where the assumed ballast states do not hold with these seat displacements (m)."""
        out = np.zeros(self.count, bool)
        for j, (defect, state, w) in enumerate(zip(self.defective, touching, w_seat)):
            _, _, z, vz = defect.affine(dt, bool(state))
            out[j] = not defect.consistent(z[0] + z[1] * w, vz[0] + vz[1] * w, bool(state))
        return out

    def commit(self, dt: float, w_seat: np.ndarray, touching: np.ndarray) -> np.ndarray:
        """Move every chain on; returns the defective sleepers' (pad force, ballast force, z) (3, D)."""
        for intact, w in zip(self.intact, w_seat):
            intact.commit(dt, float(w), True)
        return np.array([defect.commit(dt, float(w), bool(state))
                         for defect, w, state in zip(self.defective, w_seat, touching)]).T.reshape(3, -1)

    def state(self) -> np.ndarray:
        """Both chains' states, (2 D x 6) flattened: for a saved state."""
        return np.concatenate([chain.state for chain in (*self.intact, *self.defective)]) if self.count else np.zeros(0)

    def load(self, values: np.ndarray) -> None:
        for chain, row in zip((*self.intact, *self.defective), values.reshape(-1, 6)):
            chain.state = row.copy()


def solve_sample(defects: Defects, dt: float, w_known: np.ndarray, c0: np.ndarray, n: int,
                 contact_solve: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> tuple[np.ndarray, ...]:
    """One kernel sample with the defects: for the ballast states tried (the last ones first, switched where the
    result contradicts them), R affine in the n contact forces (:func:`eliminate`), the contacts solved by
    contact_solve(w_known at the contacts, their compliance (n, n)) -> F with it; then every chain moves on.
    Returns (F, the contacts' w (m), R (N), the defective sleepers' (Q_pad, Q_ballast, z) (3, D))."""
    touching = defects.guess()
    for _ in range(MAX_SWITCHES):
        a, b = defects.affine(dt, touching)
        shift, gain = eliminate(a, b, w_known, c0, n)
        known, compliance = w_known[:n] + c0[:n, n:] @ shift, c0[:n, :n] + c0[:n, n:] @ gain
        force = contact_solve(known, compliance)
        reaction = shift + gain @ force
        seat = w_known[n:] + c0[n:] @ np.concatenate([force, reaction])
        wrong = defects.contradicted(dt, seat, touching)
        if not wrong.any():
            break
        touching = touching ^ wrong
    return force, known + compliance @ force, reaction, defects.commit(dt, seat, touching)


def eliminate(a: np.ndarray, b: np.ndarray, w_known: np.ndarray, c0: np.ndarray, n: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """The defects' forces as affine in the contacts': R = A + B F, from R = a + b w_d and w = w_known + C0 [F; R]
    (contacts first, n of them; C0 (n + D) square, m/N). Returns (A (D,), B (D, n))."""
    c_dc, c_dd = c0[n:, :n], c0[n:, n:]
    system = np.eye(a.size) - b[:, None] * c_dd
    return np.linalg.solve(system, a + b * w_known[n:]), np.linalg.solve(system, b[:, None] * c_dc)
