"""Temporal Green's functions g(x, xi, t) of the track (paper eq. 9), band-limited to [0, f_max].

g is the vertical rail displacement at x (m, down) at time t after a unit downward impulse (1 N s)
at xi, so g has units m/(N s) and the response to a force P(t) is w = int g(t - tau) P(tau) dtau.
(The paper's g is for a force of -1 in +v; its eq. (9) also has exp(j omega tau) for exp(j omega t).)

Causality is used as the paper does: for t > 0, g(t) = (2/pi) int_0^Omega Re R(omega) cos(omega t) d omega,
the inverse transform of the even extension of g, which is continuous at t = 0 although g jumps
there (the Timoshenko shear wave gives g(x, x, 0+) = 1 / (2 sqrt(m kappa G S)) != 0); g(t < 0) = 0.
The integral is the trapezoidal rule on a uniform grid f_k = k df, k = 0..f_max/df, which is exact
for the df-periodic repetition of g: choose 1/df well beyond the decay time (default 1 Hz -> 1 s,
while g decays below 0.1 % of its peak within 0.1 s). The f = 0 sample is the static flexibility.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .receptance import static_receptance, vertical_receptance
from .track import TrackParameters

PAPER_F_MAX_HZ = 2200.0
DEFAULT_DF_HZ = 1.0


@dataclass(frozen=True)
class Band:
    """Uniform frequency grid 0, df, ..., f_max (Hz) with trapezoidal weights for g = sum_k weight_k Re R_k cos(w_k t)."""

    f_max: float = PAPER_F_MAX_HZ
    df: float = DEFAULT_DF_HZ

    def __post_init__(self) -> None:
        if not (self.f_max > 0 and self.df > 0 and np.isfinite(self.f_max) and np.isfinite(self.df)):
            raise ValueError(f"band needs f_max > 0 and df > 0 (Hz), got f_max={self.f_max}, df={self.df}")
        count = self.f_max / self.df
        if abs(count - round(count)) > 1e-9 * count:
            raise ValueError(f"f_max ({self.f_max} Hz) must be a multiple of df ({self.df} Hz)")

    @property
    def frequencies(self) -> np.ndarray:
        """Grid, Hz, starting at 0."""
        return self.df * np.arange(round(self.f_max / self.df) + 1)

    @property
    def weights(self) -> np.ndarray:
        """(2/pi) d omega trapezoidal weights = 4 df (half at both ends), 1/s."""
        w = np.full(self.frequencies.size, 4.0 * self.df)
        w[[0, -1]] *= 0.5
        return w


def receptance_with_static(track: TrackParameters, x: np.ndarray, xi: np.ndarray, f_hz: np.ndarray,
                           n_sleepers: int | None = None, response: str = "w") -> np.ndarray:
    """Receptance (nf, nx, nxi), m/N (or N m/N for `response` "M", the rail's sagging moment), at frequencies
    f_hz >= 0; rows with f = 0 hold the static flexibility."""
    f_hz = np.asarray(f_hz, dtype=float)
    out = np.empty((f_hz.size, np.size(x), np.size(xi)), complex)
    static = f_hz == 0
    if np.any(static):
        out[static] = static_receptance(track, x, xi, n_sleepers, response)
    if not np.all(static):
        out[~static] = vertical_receptance(track, x, xi, f_hz[~static], n_sleepers, response)
    return out


def green_from_receptance(receptance: np.ndarray, band: Band, t: np.ndarray) -> np.ndarray:
    """g(t) (nt, ...) in m/(N s) from receptance (nf, ...) on the band grid; zero for t < 0."""
    t = np.asarray(t, dtype=float)
    cos = np.cos(2 * np.pi * np.outer(t, band.frequencies)) * band.weights  # (nt, nf)
    flat = receptance.real.reshape(receptance.shape[0], -1)
    g = (cos @ flat).reshape(t.shape + receptance.shape[1:])
    return np.where((t >= 0).reshape(t.shape + (1,) * (receptance.ndim - 1)), g, 0.0)


def green_function(track: TrackParameters, x: np.ndarray | float, xi: np.ndarray | float, t: np.ndarray,
                   band: Band = Band(), n_sleepers: int | None = None) -> np.ndarray:
    """Temporal Green's function g(x, xi, t): (nt, nx, nxi), m/(N s); x, xi in m, t in s."""
    x, xi = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(xi, float))
    return green_from_receptance(receptance_with_static(track, x, xi, band.frequencies, n_sleepers), band, t)


def shear_wave_jump(track: TrackParameters) -> float:
    """g(x, x, 0+) of the free Timoshenko rail (infinite band), m/(N s): 1 / (2 sqrt(m kappa G S))."""
    return 1.0 / (2.0 * np.sqrt(track.m * track.shear_stiffness))
