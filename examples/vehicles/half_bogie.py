"""Half bogie (one rail side of a bogie): the equations of three example vehicles and their integrator.

numpy only and free of FMI, so it can be read, tested and reused on its own; the FMU scripts
(``half_bogie_frame.py``, ``sprung_half_bogie.py``, ``half_bogie_with_wheels.py``) vendor it.

Conventions: SI units; every vertical coordinate is a displacement from the static equilibrium of
the start, positive DOWN; forces in N. Wheel 1 leads, wheel 2 trails, wheelbase 2 a.

    frame        M zf''    = B + M g - S_1 - S_2          B = 2 S0 - M g (car body, at the centre)
                 J theta'' = a (S_2 - S_1)                theta > 0: leading end down
    attachments  za_1 = zf + a theta,  za_2 = zf - a theta     (vza likewise)
    suspension   S_i = S0 + k (za_i - z_i) + c (vza_i - vz_i)  (pushes the frame up, wheel i down)
    wheels       m z_i''   = S_i + m g - F_i              F_i: contact force pushing wheel i up
    contacts     x_1 = x0 + v t,  x_2 = x0 - 2 a + v t

Inputs are held over a step; the state is advanced by the parameter ``integration`` (:data:`INTEGRATIONS`):
``rk4``, classical RK4 with n = ceil(h / internal_step) equal sub-steps (the default); ``zoh``, the exact
zero-order hold (the matrix exponential of the linear ODE with the inputs held); ``trapezoidal``, one step of
Newmark's average acceleration per communication step (beta = 1/4, gamma = 1/2; on this first-order system the
trapezoidal rule), the derivative at the step's start being the one the previous step ended with, computed with
the previous step's inputs, as an exported model that holds its inputs integrates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

__all__ = ["Parameters", "Port", "Vehicle", "FRAME", "SPRUNG", "WITH_WHEELS", "VEHICLES", "INTEGRATIONS",
           "attachments", "suspension_forces", "frame_accelerations", "wheel_accelerations",
           "contact_kinematics", "substeps", "rk4", "affine_system", "expm", "zero_order_hold", "trapezoidal"]

#: the integrators of the ``integration`` parameter
INTEGRATIONS = ("rk4", "zoh", "trapezoidal")


@dataclass
class Parameters:
    """The vehicle's parameters (SI). ``metadata``: unit and description, used by the FMUs."""

    frame_mass: float = field(default=1300.0, metadata={"unit": "kg", "description": "bogie frame mass M (of this half bogie)"})
    frame_pitch_inertia: float = field(default=1000.0, metadata={"unit": "kg.m2", "description": "frame pitch moment of inertia J"})
    semi_wheelbase: float = field(default=1.25, metadata={"unit": "m", "description": "half the wheelbase, a"})
    static_load: float = field(default=60000.0, metadata={"unit": "N", "description": "static primary-suspension force per wheel, S0"})
    speed: float = field(default=40.0, metadata={"unit": "m/s", "description": "vehicle speed v"})
    x0: float = field(default=0.0, metadata={"unit": "m", "description": "position of the leading contact at t = 0"})
    gravity: float = field(default=9.81, metadata={"unit": "m/s2", "description": "gravitational acceleration g"})
    suspension_stiffness: float = field(default=1.2e6, metadata={"unit": "N/m", "description": "primary-suspension stiffness k per wheel"})
    suspension_damping: float = field(default=1.0e4, metadata={"unit": "N.s/m", "description": "primary-suspension damping c per wheel"})
    wheel_mass: float = field(default=600.0, metadata={"unit": "kg", "description": "mass m of each wheel (unsprung)"})
    internal_step: float = field(default=2.5e-5, metadata={"unit": "s", "description": "longest internal RK4 sub-step"})
    integration: str = field(default="rk4", metadata={"unit": "", "description": (
        "how the state is advanced with the inputs held over a step: rk4 (classical Runge-Kutta, the default), "
        "zoh (exact zero-order hold, the matrix exponential), trapezoidal (one step of Newmark's average "
        "acceleration per communication step, the acceleration at its start the previous step's, computed with the "
        "previous step's inputs)")})

    @property
    def body_load(self) -> float:
        """B = 2 S0 - M g (N): the car body's constant load on the frame centre, positive down."""
        return 2.0 * self.static_load - self.frame_mass * self.gravity

    @property
    def static_contact_force(self) -> float:
        """S0 + m g (N): each wheel's contact force in static equilibrium."""
        return self.static_load + self.wheel_mass * self.gravity

    def problems(self, names: tuple[str, ...]) -> list[str]:
        """What is wrong with the named parameters (empty: all valid)."""
        positive = {"frame_mass", "frame_pitch_inertia", "semi_wheelbase", "wheel_mass", "internal_step"}
        non_negative = {"suspension_stiffness", "suspension_damping"}
        found = []
        for name in names:
            value = getattr(self, name)
            if name == "integration":
                if value not in INTEGRATIONS:
                    found.append(f"integration = {value!r} must be one of {', '.join(INTEGRATIONS)}")
            elif not math.isfinite(value):
                found.append(f"{name} = {value!r} is not finite")
            elif name in positive and not value > 0:
                found.append(f"{name} = {value!r} must be positive")
            elif name in non_negative and value < 0:
                found.append(f"{name} = {value!r} must not be negative")
        return found


PARAMETER_INFO = {f.name: (f.metadata["unit"], f.metadata["description"]) for f in fields(Parameters)}
FRAME_PARAMETERS = ("frame_mass", "frame_pitch_inertia", "semi_wheelbase", "static_load", "speed", "x0", "gravity")
SUSPENSION_PARAMETERS = ("suspension_stiffness", "suspension_damping")


# --- the equations (vectorised over the two wheels: arrays of shape (2,)) ---------------------------

def attachments(p: Parameters, zf: float, theta: float, vzf: float, vtheta: float) -> tuple[np.ndarray, np.ndarray]:
    """za_i, vza_i: the frame's suspension attachment points above wheels 1 and 2 (m, m/s, down)."""
    a = p.semi_wheelbase
    return np.array([zf + a * theta, zf - a * theta]), np.array([vzf + a * vtheta, vzf - a * vtheta])


def suspension_forces(p: Parameters, za: np.ndarray, vza: np.ndarray, z: np.ndarray, vz: np.ndarray) -> np.ndarray:
    """S_i = S0 + k (za_i - z_i) + c (vza_i - vz_i) (N): pushes the frame up and wheel i down."""
    return p.static_load + p.suspension_stiffness * (za - z) + p.suspension_damping * (vza - vz)


def frame_accelerations(p: Parameters, S: np.ndarray) -> tuple[float, float]:
    """zf'' = (B + M g - S_1 - S_2) / M,  theta'' = a (S_2 - S_1) / J."""
    M = p.frame_mass
    return ((p.body_load + M * p.gravity - S[0] - S[1]) / M,
            p.semi_wheelbase * (S[1] - S[0]) / p.frame_pitch_inertia)


def wheel_accelerations(p: Parameters, S: np.ndarray, F: np.ndarray) -> np.ndarray:
    """z_i'' = (S_i + m g - F_i) / m."""
    m = p.wheel_mass
    return (S + m * p.gravity - F) / m


def contact_kinematics(p: Parameters, t: float) -> tuple[np.ndarray, np.ndarray]:
    """x_1 = x0 + v t, x_2 = x0 - 2 a + v t (m) and the contact speeds (m/s)."""
    x1 = p.x0 + p.speed * t
    return np.array([x1, x1 - 2.0 * p.semi_wheelbase]), np.array([p.speed, p.speed])


# --- the integrator -----------------------------------------------------------------------------------

def substeps(h: float, internal_step: float) -> int:
    """n = ceil(h / internal_step) equal sub-steps; a ratio a rounding error above an integer counts as it
    (1e-3 / 2.5e-5 is 40.000000000000007 in floating point: 40 sub-steps, not 41)."""
    return max(1, math.ceil(h / internal_step * (1.0 - 1e-12)))


def rk4(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray, h: float, n: int) -> np.ndarray:
    """y after n classical Runge-Kutta (RK4) steps of h / n of the autonomous system y' = f(y)."""
    dt = h / n
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        y = y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


def affine_system(f: Callable[[np.ndarray], np.ndarray], size: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of an affine f(y) = A y + b on R^size (the vehicles' equations with the inputs held), by columns
    f(e_j) - f(0) (exact for an affine f, up to rounding)."""
    b = f(np.zeros(size))
    return np.column_stack([f(column) - b for column in np.eye(size)]), b


def expm(matrix: np.ndarray) -> np.ndarray:
    """exp(matrix) by scaling and squaring a degree-18 Taylor polynomial (scaled to norm <= 1/2: the truncation
    is below 1e-20 of the norm, the result is rounding-limited; numpy only)."""
    squarings = max(0, int(np.ceil(np.log2(max(np.linalg.norm(matrix, 1), 1e-300) / 0.5))))
    scaled = matrix / 2.0**squarings
    term = result = np.eye(matrix.shape[0])
    for k in range(1, 19):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def zero_order_hold(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray, h: float) -> np.ndarray:
    """y after h of the affine y' = f(y) exactly: the last column of exp([[A h, b h], [0, 0]]) (A, b:
    :func:`affine_system`)."""
    a, b = affine_system(f, y.size)
    augmented = np.zeros((y.size + 1, y.size + 1))
    augmented[:-1, :-1], augmented[:-1, -1] = a * h, b * h
    return expm(augmented)[:-1] @ np.append(y, 1.0)


def trapezoidal(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray, h: float,
                start_derivative: np.ndarray) -> np.ndarray:
    """y after one trapezoidal step h of the affine y' = f(y), y_new = y + h/2 (start_derivative + f(y_new)) (for
    q, q' Newmark's average acceleration); start_derivative: y' at the step's start as the previous step ended."""
    a, b = affine_system(f, y.size)
    return np.linalg.solve(np.eye(y.size) - h / 2 * a, y + h / 2 * (start_derivative + b))


# --- the three vehicles -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Port:
    """An input or output of a vehicle: one value per wheel, ``name[1]`` and ``name[2]``."""

    name: str
    unit: str
    description: str  # "{i}" stands for the wheel's number
    start: Callable[[Parameters], float] | None = None  # inputs: the start value (static equilibrium)
    feedthrough: tuple[str, ...] = ()  # outputs: the inputs of the same wheel it depends on directly


STATE_PORTS = (Port("x", "m", "position of contact {i} along the rail"),
               Port("v", "m/s", "speed of contact {i} along the rail"))
ATTACHMENT = Port("za", "m", "frame attachment point above wheel {i}: displacement, positive down")


class Vehicle:
    """A half bogie: its state y = (q, q') with q the coordinates ``coordinates``, its inputs (held over a
    step) and its outputs. Subclasses differ only in what they carry (suspension, wheels)."""

    name = ""
    coordinates: tuple[str, ...] = ("zf", "theta")
    parameters: tuple[str, ...] = FRAME_PARAMETERS + ("internal_step", "integration")
    calculated: tuple[str, ...] = ("body_load",)
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()

    def initial_state(self) -> np.ndarray:
        """The static equilibrium of the start: every displacement and velocity zero."""
        return np.zeros(2 * len(self.coordinates))

    def initial_inputs(self, p: Parameters) -> dict[str, np.ndarray]:
        return {port.name: np.full(2, port.start(p)) for port in self.inputs}

    def frame_attachments(self, p: Parameters, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.coordinates)
        return attachments(p, y[0], y[1], y[n], y[n + 1])

    def derivative(self, p: Parameters, y: np.ndarray, u: dict[str, np.ndarray]) -> np.ndarray:
        raise NotImplementedError

    def values(self, p: Parameters, t: float, y: np.ndarray, u: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every output at time t for the state y and the inputs u."""
        x, v = contact_kinematics(p, t)
        return {"x": x, "v": v}

    def advance(self, p: Parameters, y: np.ndarray, u: dict[str, np.ndarray], h: float,
                u_before: dict[str, np.ndarray]) -> np.ndarray:
        """The state after a step h with the inputs u held, by p.integration: rk4 with sub-steps <= internal_step,
        zoh exactly, trapezoidal in one step from the derivative with u_before, the inputs held over the previous
        step (at the first step: u)."""
        f = lambda state: self.derivative(p, state, u)  # noqa: E731
        if p.integration == "zoh":
            return zero_order_hold(f, y, h)
        if p.integration == "trapezoidal":
            return trapezoidal(f, y, h, self.derivative(p, y, u_before))
        return rk4(f, y, h, substeps(h, p.internal_step))


class Frame(Vehicle):
    """HalfBogieFrame: the frame alone; the rail FMU carries the wheels and the primary suspension."""

    name = "HalfBogieFrame"
    inputs = (Port("S", "N", "primary-suspension force at attachment {i}, pushing the frame up",
                   start=lambda p: p.static_load),)
    outputs = (ATTACHMENT, Port("vza", "m/s", "velocity of the frame attachment point above wheel {i}, positive down"),
               *STATE_PORTS)

    def derivative(self, p, y, u):
        return np.array([y[2], y[3], *frame_accelerations(p, u["S"])])

    def values(self, p, t, y, u):
        za, vza = self.frame_attachments(p, y)
        return {"za": za, "vza": vza, **super().values(p, t, y, u)}


class Sprung(Vehicle):
    """SprungHalfBogie: frame + primary suspension; the rail FMU carries the wheels."""

    name = "SprungHalfBogie"
    parameters = Vehicle.parameters + SUSPENSION_PARAMETERS
    inputs = (Port("z", "m", "displacement of wheel {i}, positive down", start=lambda p: 0.0),
              Port("vz", "m/s", "velocity of wheel {i}, positive down", start=lambda p: 0.0))
    outputs = (Port("S", "N", "primary-suspension force on wheel {i}, positive pushing it down", feedthrough=("z", "vz")),
               *STATE_PORTS, ATTACHMENT)

    def suspension(self, p, y, u):
        return suspension_forces(p, *self.frame_attachments(p, y), u["z"], u["vz"])

    def derivative(self, p, y, u):
        return np.array([y[2], y[3], *frame_accelerations(p, self.suspension(p, y, u))])

    def values(self, p, t, y, u):
        return {"S": self.suspension(p, y, u), **super().values(p, t, y, u), "za": self.frame_attachments(p, y)[0]}


class WithWheels(Vehicle):
    """HalfBogieWithWheels: frame + primary suspension + wheels; the rail FMU is only the contact."""

    name = "HalfBogieWithWheels"
    coordinates = ("zf", "theta", "z1", "z2")
    parameters = Vehicle.parameters + SUSPENSION_PARAMETERS + ("wheel_mass",)
    calculated = Vehicle.calculated + ("static_contact_force",)
    inputs = (Port("F", "N", "contact force on wheel {i}, positive pushing the wheel up",
                   start=lambda p: p.static_contact_force),)
    outputs = (Port("z", "m", "displacement of wheel {i}, positive down"),
               Port("vz", "m/s", "velocity of wheel {i}, positive down"),
               *STATE_PORTS,
               Port("S", "N", "primary-suspension force on wheel {i}, positive pushing it down"))

    def suspension(self, p, y):
        return suspension_forces(p, *self.frame_attachments(p, y), y[2:4], y[6:8])

    def derivative(self, p, y, u):
        S = self.suspension(p, y)
        return np.concatenate((y[4:], frame_accelerations(p, S), wheel_accelerations(p, S, u["F"])))

    def values(self, p, t, y, u):
        return {"z": y[2:4], "vz": y[6:8], **super().values(p, t, y, u), "S": self.suspension(p, y)}


FRAME, SPRUNG, WITH_WHEELS = Frame(), Sprung(), WithWheels()
VEHICLES = {vehicle.name: vehicle for vehicle in (FRAME, SPRUNG, WITH_WHEELS)}
