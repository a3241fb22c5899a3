"""Wheels and rail solved together (monolithic): the reference that co-simulations are checked against."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact import ContactParameters, Roughness, contact_forces
from .kernel import GreenKernel
from .streaming import RailStream
from .wheel import WheelParameters, implicit_step, static_state


def simulate_monolithic(kernel: GreenKernel, wheels: list[WheelParameters], duration: float,
                        cross_coupling: bool = True, times: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Wheels and rail solved together, one kernel dt at a time; starts in static equilibrium.

    times (s): the time of each step as a co-simulation master hands it to the wheels (they place
    themselves at x0 + v t): default k dt; give a master's own time points to compare like with like
    (Ecos sums its steps, libcosim counts integer nanoseconds: their t differ from k dt in the last bits). The
    start is one kernel step before the first time point (default: at -dt; a co-simulation's t_k + h: at 0).
    Returns times (s), and per wheel the contact force F (N), rail displacement w (m) and z (m).
    """
    dt, n = kernel.dt, int(round(duration / kernel.dt))
    times = dt * np.arange(n) if times is None else np.asarray(times, dtype=float)[:n]
    if times.size < n:
        raise ValueError(f"{times.size} time points for {n} steps")
    positions0 = np.array([wh.position(times[0] - dt) for wh in wheels])  # the sample before the first time point
    loads = np.array([wh.static_load for wh in wheels])
    speeds = np.array([wh.speed for wh in wheels])
    stream = RailStream(kernel, len(wheels), cross_coupling=cross_coupling)
    stream.start(loads, positions0, speeds=speeds)  # steady moving loads up to t = 0
    c0, c1 = stream.compliances(0, speeds)
    w_start = stream.predicted(0, speeds) + (c0 + c1) * loads  # the rail under the steady moving loads
    states = [static_state(wh, w_start[i], positions0[i]) for i, wh in enumerate(wheels)]
    out = {"t": times, "F": np.zeros((n, len(wheels))), "w": np.zeros((n, len(wheels))),
           "z": np.zeros((n, len(wheels)))}
    for k in range(n):
        predicted, (c0, c1) = stream.predicted(0, speeds), stream.compliances(0, speeds)
        forces, positions = np.zeros(len(wheels)), np.zeros(len(wheels))
        for i, wh in enumerate(wheels):
            positions[i] = wh.position(times[k])
            w_known = predicted[i] + c1[i] * states[i].force
            states[i] = implicit_step(wh, states[i], dt, w_known, c0[i], wh.roughness(positions[i]))
            forces[i] = states[i].force
            out["w"][k, i] = w_known + c0[i] * forces[i]
            out["z"][k, i] = states[i].z
        out["F"][k] = forces
        stream.advance(1)
        stream.set_inputs(forces, positions)
    return out


@dataclass(frozen=True)
class HalfBogie:
    """One rail side of a bogie: frame (bounce, pitch; SI: kg, kg m^2), two wheels 2 a apart (m) on primary
    suspensions, at speed m/s; the leading contact at x0 (m) at t = 0. Frame and contact data as the example
    vehicles (examples/vehicles): a car-body load keeps the frame in equilibrium at S = S0 per wheel."""

    frame_mass: float = 1300.0
    frame_pitch_inertia: float = 1000.0
    semi_wheelbase: float = 1.25
    speed: float = 40.0
    x0: float = 0.0
    contact: ContactParameters = ContactParameters()

    def positions(self, t: float) -> np.ndarray:
        """Contact positions (leading, trailing), m."""
        return self.x0 + self.speed * t - np.array([0.0, 2 * self.semi_wheelbase])

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, K, D) of u = (zf, theta, z1, z2) from the static equilibrium: M u'' + C u' + K u = f0 - W^T F,
        D u = za - z (the suspension's compression change, m)."""
        a, p = self.semi_wheelbase, self.contact
        mass = np.diag([self.frame_mass, self.frame_pitch_inertia, p.mass, p.mass])
        deflection = np.array([[1.0, a, -1.0, 0.0], [1.0, -a, 0.0, -1.0]])
        return mass, p.suspension_damping * deflection.T @ deflection, p.suspension_stiffness * deflection.T @ deflection, deflection


def simulate_vehicle_monolithic(kernel: GreenKernel, bogie: HalfBogie, duration: float,
                                roughness: Roughness = Roughness(), cross_coupling: bool = True) -> dict[str, np.ndarray]:
    """Half bogie, wheels, Hertz contacts and rail solved together at every kernel sample (Newmark average
    acceleration for the vehicle, the rail's affine response for w (RailStream.compliance_matrices), both contact
    forces iterated to convergence);
    starts in static equilibrium. Returns t (s, k dt, k = 0..), and per contact F (N), w (m), z (m, wheel from the
    start's equilibrium), S (N, suspension force)."""
    dt, n = kernel.dt, int(round(duration / kernel.dt))
    p = bogie.contact
    mass, damping, stiffness, deflection = bogie.matrices()
    wheels = np.array([[0.0, 0, 1, 0], [0, 0, 0, 1]])
    effective = mass + dt / 2 * damping + dt * dt / 4 * stiffness
    response = np.linalg.solve(effective, wheels.T)  # a_new per unit contact force (with a minus sign)
    coupling = dt * dt / 4 * wheels @ response  # wheel z per unit contact force, m/N (2 x 2)
    load = np.full(2, p.static_force)
    f0 = np.array([0.0, 0.0, load[0], load[1]])
    stream = RailStream(kernel, 2, cross_coupling=cross_coupling)
    speeds = np.full(2, bogie.speed)
    x = bogie.positions(0.0)
    stream.start(load, x, speeds=speeds)
    offset = stream.displacements()[:2] + (load / p.hertz_constant) ** (2 / 3) - roughness(x)
    u = np.zeros(4)
    velocity = np.concatenate([[0.0, 0.0], -bogie.speed * roughness.slope(x)])
    acceleration = np.linalg.solve(mass, f0 - damping @ velocity - wheels.T @ load)
    force = load.copy()
    out = {"t": dt * np.arange(n + 1), "F": np.zeros((n + 1, 2)), "w": np.zeros((n + 1, 2)),
           "z": np.zeros((n + 1, 2)), "S": np.zeros((n + 1, 2))}
    _record(out, 0, force, stream.displacements()[:2], u, velocity, deflection, p)
    for k in range(1, n + 1):
        c0, c1 = stream.compliance_matrices(speeds)
        w_known = stream.predicted(0, speeds) + c1 @ force
        x = bogie.positions(k * dt)
        u_free, v_free = u + dt * velocity + dt * dt / 4 * acceleration, velocity + dt / 2 * acceleration
        free = np.linalg.solve(effective, f0 - damping @ v_free - stiffness @ u_free)
        base = wheels @ (u_free + dt * dt / 4 * free) + offset - w_known + roughness(x)
        force = contact_forces(base, coupling + c0, p.hertz_constant, force)
        acceleration = free - response @ force
        u, velocity = u_free + dt * dt / 4 * acceleration, v_free + dt / 2 * acceleration
        w = w_known + c0 @ force
        stream.advance(1)
        stream.set_inputs(force, x)
        _record(out, k, force, w, u, velocity, deflection, p)
    return out


def _record(out: dict, k: int, force: np.ndarray, w: np.ndarray, u: np.ndarray, velocity: np.ndarray,
            deflection: np.ndarray, p: ContactParameters) -> None:
    out["F"][k], out["w"][k], out["z"][k] = force, w, u[2:]
    out["S"][k] = p.static_load + p.suspension_stiffness * deflection @ u + p.suspension_damping * deflection @ velocity
