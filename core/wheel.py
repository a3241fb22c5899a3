"""Wheel on the rail through a Hertz contact: the wheel model and its implicit contact step (numpy only:
runs inside the Wheel FMU, which needs no rail runtime; the monolithic reference is in coupled.py).

Wheel (rigid unsprung mass, z positive down): M z'' = P0 - F, compression d = z - w + r,
F = C_H max(d, 0)^(3/2), roughness r(x) = a sin(2 pi (x - x0) / lambda) (+ r_extra), x = x0 + v t.

Time stepping (dt = the rail kernel's): Newmark average acceleration for z, and the rail's
displacement at the new time as the affine map the rail stream provides,
w_n = w_pred + C1 F_{n-1} + C0 F_n (see RailStream.predicted). The contact force F_n is then the
root of one monotone scalar equation, solved by safeguarded Newton: the stiff Hertz spring never
sees a delayed rail, which is what makes 25 us steps stable and accurate.

Times: a step takes the state of t_{n-1} to the state of t_n = t_{n-1} + dt (the roughness given is the one at
x(t_n)); the Wheel FMU's doStep(t, h) is one step with t_n = t + h, and its outputs are those of t_n. The start
(static_state) is the state of the start time, at the position of that time.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class WheelParameters:
    """SI: mass kg, static_load N, hertz_constant N/m^1.5, speed m/s, x0 m, roughness m and m."""

    mass: float = 600.0
    static_load: float = 60000.0
    hertz_constant: float = 9.4e10
    speed: float = 40.0
    x0: float = 0.0
    roughness_amplitude: float = 0.0
    roughness_wavelength: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and np.isfinite(value)):
                raise ValueError(f"wheel {f.name} must be a finite number, got {value!r}")
        for name in ("mass", "static_load", "hertz_constant", "roughness_wavelength"):
            if getattr(self, name) <= 0:
                raise ValueError(f"wheel {name} must be > 0, got {getattr(self, name)!r}")
        if self.roughness_amplitude < 0:
            raise ValueError(f"wheel roughness_amplitude must be >= 0, got {self.roughness_amplitude!r}")

    def position(self, t: float) -> float:
        return self.x0 + self.speed * t

    def roughness(self, x: float) -> float:
        return self.roughness_amplitude * np.sin(2 * np.pi * (x - self.x0) / self.roughness_wavelength)

    def roughness_slope(self, x: float) -> float:
        """dr/dx at x."""
        k = 2 * np.pi / self.roughness_wavelength
        return self.roughness_amplitude * k * np.cos(k * (x - self.x0))

    @property
    def static_compression(self) -> float:
        """(P0 / C_H)^(2/3), m."""
        return (self.static_load / self.hertz_constant) ** (2 / 3)


@dataclass
class WheelState:
    """z (m), z' (m/s), z'' (m/s^2) and the contact force F (N) at the last solved time."""

    z: float
    velocity: float
    acceleration: float
    force: float


def static_state(wheel: WheelParameters, rail_displacement: float, x: float, r_extra: float = 0.0) -> WheelState:
    """Equilibrium start on a rail displaced by rail_displacement (m) at x: F = P0, z'' = 0, and the wheel
    already following the roughness (z' = -v dr/dx), so the start is smooth rather than an impact."""
    z = rail_displacement + wheel.static_compression - wheel.roughness(x) - r_extra
    return WheelState(z=z, velocity=-wheel.speed * wheel.roughness_slope(x), acceleration=0.0, force=wheel.static_load)


def implicit_step(wheel: WheelParameters, state: WheelState, dt: float, w_known: float, c0: float,
                  roughness: float) -> WheelState:
    """Advance one dt, from t to t + dt: Newmark average acceleration, with the rail at t + dt as w = w_known + c0 F
    (F the new force, of t + dt; roughness at x(t + dt))."""
    m, p0, ch = wheel.mass, wheel.static_load, wheel.hertz_constant
    z_free = state.z + dt * state.velocity + dt * dt / 4 * (state.acceleration + p0 / m)
    slope = dt * dt / (4 * m) + c0  # d(compression)/dF < 0 by this much
    base = z_free - w_known + roughness  # compression if F = 0
    force = hertz_root(base, slope, ch)
    acceleration = (p0 - force) / m
    z = z_free - dt * dt / (4 * m) * force
    velocity = state.velocity + dt / 2 * (state.acceleration + acceleration)
    return WheelState(z=z, velocity=velocity, acceleration=acceleration, force=force)


def explicit_step(wheel: WheelParameters, state: WheelState, dt: float, w_rail: float,
                  roughness: float) -> WheelState:
    """The naive alternative, from t to t + dt: explicit update of z, force at t + dt from the rail displacement of
    the last exchange (roughness at x(t + dt))."""
    z = state.z + dt * state.velocity + dt * dt / 2 * state.acceleration
    force = wheel.hertz_constant * max(z - w_rail + roughness, 0.0) ** 1.5
    acceleration = (wheel.static_load - force) / wheel.mass
    velocity = state.velocity + dt / 2 * (state.acceleration + acceleration)
    return WheelState(z=z, velocity=velocity, acceleration=acceleration, force=force)


def hertz_root(base: float, slope: float, ch: float) -> float:
    """F >= 0 with F = ch max(base - slope F, 0)^1.5 (unique: the right side decreases in F)."""
    if base <= 0:
        return 0.0  # loss of contact
    lo, hi = 0.0, base / slope  # at hi the compression is zero
    force = min(ch * base**1.5, 0.5 * (lo + hi))
    for _ in range(200):
        compression = max(base - slope * force, 0.0)
        residual = force - ch * compression**1.5
        if abs(residual) <= 1e-12 * max(force, 1.0):
            break  # converged: return the force whose residual was checked
        if residual > 0:
            hi = force
        else:
            lo = force
        step = force - residual / (1 + 1.5 * ch * slope * np.sqrt(compression))
        force = step if lo < step < hi else 0.5 * (lo + hi)
        if hi - lo <= 1e-15 * max(hi, 1.0):
            break
    return float(force)
