"""Free rail: the closed-form Green's functions solve the Timoshenko/bar equations with the right jumps."""

from __future__ import annotations

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.free_rail import free_rail_receptance, free_rail_waves

FREQS = [50.0, 700.0, 2200.0, 6000.0]  # 6000 Hz is above the shear cut-off (5.36 kHz): second spectrum


def _derivatives(track: TrackParameters, x0: float, omega: float, h: float = 1e-4):
    x = x0 + h * np.arange(-1, 2)
    val = free_rail_receptance(track, x, np.array([omega]))[0]
    return val[1], (val[2] - val[0]) / (2 * h), (val[2] - 2 * val[1] + val[0]) / h**2


@pytest.mark.parametrize("f", FREQS)
def test_receptance_satisfies_equations_of_motion_away_from_source(track: TrackParameters, f: float) -> None:
    omega = 2 * np.pi * f
    q, dq, ddq = _derivatives(track, 0.37, omega)
    ks, ei = track.shear_stiffness, track.bending_stiffness
    residual = np.stack([
        track.E * track.S * ddq[0] + track.m * omega**2 * q[0],
        ks * (ddq[1] - dq[2]) + track.m * omega**2 * q[1],
        ks * (dq[1] - q[2]) + ei * ddq[2] + track.rho * track.I * omega**2 * q[2],
    ])
    # each term is of order one (unit force): finite differences leave ~1e-6
    assert np.max(np.abs(residual)) < 1e-5


@pytest.mark.parametrize("f", FREQS)
def test_unit_force_jumps_at_the_source(track: TrackParameters, f: float) -> None:
    omega = np.array([2 * np.pi * f])
    h = 1e-5
    at = free_rail_receptance(track, np.array([-2 * h, -h, 0.0, h, 2 * h]), omega)[0]
    right = (-3 * at[2] + 4 * at[3] - at[4]) / (2 * h)
    left = (3 * at[2] - 4 * at[1] + at[0]) / (2 * h)
    jump = right - left  # columns: unit f_u, f_v, f_theta
    normal_force = track.E * track.S * jump[0]
    shear_force = track.shear_stiffness * jump[1]  # theta is continuous, so [v' - theta] = [v']
    moment = track.bending_stiffness * jump[2]
    np.testing.assert_allclose(normal_force, [-1, 0, 0], atol=1e-5)
    np.testing.assert_allclose(shear_force, [0, -1, 0], atol=1e-5)
    np.testing.assert_allclose(moment, [0, 0, -1], atol=1e-5)


def test_waves_are_outgoing_and_absorb_power(track: TrackParameters) -> None:
    omega = 2 * np.pi * np.linspace(1, 6000, 600)
    waves = free_rail_waves(track, omega)
    assert np.all(waves.k.imag <= 1e-12)
    point = free_rail_receptance(track, np.array([0.0]), omega)[:, 0]
    # a point force feeds power into the rail: Im H < 0 for exp(j w t)
    assert np.all(point[:, 1, 1].imag < 0) and np.all(point[:, 0, 0].imag < 0)


def test_each_wave_is_rank_one_and_mirror_symmetric(track: TrackParameters) -> None:
    omega = np.array([2 * np.pi * 300.0])
    h_plus = free_rail_receptance(track, np.array([0.4]), omega)[0, 0]
    h_minus = free_rail_receptance(track, np.array([-0.4]), omega)[0, 0]
    mirror = np.diag([-1.0, 1.0, -1.0])
    np.testing.assert_allclose(h_minus, mirror @ h_plus @ mirror, rtol=1e-13)
    # reciprocity of the free rail: H(x) = H(-x)^T
    np.testing.assert_allclose(h_plus, h_minus.T, rtol=1e-12, atol=1e-25)


def test_dispersion_of_propagating_bending_wave(track: TrackParameters) -> None:
    """k1 solves EI k^4 - w^2 (rho I + m EI / kGS) k^2 + m w^2 (rho I w^2 / kGS - 1) = 0 (eq. 20's H_x)."""
    omega = 2 * np.pi * np.array([100.0, 772.0, 2000.0])
    k = free_rail_waves(track, omega).k[:, 1]
    ks, ei = track.shear_stiffness, track.bending_stiffness
    value = ei * k**4 - omega**2 * (track.rho * track.I + track.m * ei / ks) * k**2 + track.m * omega**2 * (
        track.rho * track.I * omega**2 / ks - 1)
    assert np.max(np.abs(value) / (ei * np.abs(k) ** 4)) < 1e-12
