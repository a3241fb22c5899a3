"""Moving-load response (eq. 6): limits, superposition, harmonic steady state, convergence in dt."""

from __future__ import annotations

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.moving_load import moving_load_response
from railgreen.receptance import static_receptance, vertical_receptance


def test_standing_constant_force_settles_to_static(track: TrackParameters) -> None:
    dt, n = 2.5e-5, 12000
    w = moving_load_response(track, [0.0, 1.0], np.ones(n), np.zeros(n), dt)
    static = static_receptance(track, [0.0, 1.0], [0.0])[:, 0]
    np.testing.assert_allclose(w[-1], static, rtol=1e-3)


def test_standing_harmonic_force_reaches_receptance_amplitude(track: TrackParameters) -> None:
    dt, n, f = 2.5e-5, 16000, 460.0
    t = dt * np.arange(n)
    w = moving_load_response(track, [0.0], np.sin(2 * np.pi * f * t), np.zeros(n), dt)[:, 0]
    tail = t > 0.3
    amplitude = np.abs(vertical_receptance(track, [0.0], [0.0], [f])[0, 0, 0])
    assert np.max(np.abs(w[tail])) == pytest.approx(amplitude, rel=2e-3)


def test_superposition_of_two_forces(track: TrackParameters) -> None:
    dt, n = 5e-5, 1500
    t = dt * np.arange(n)
    p1, x1 = np.ones(n), -1.0 + 40 * t
    p2, x2 = np.sin(2 * np.pi * 300 * t), -3.5 + 40 * t
    both = moving_load_response(track, [0.0], np.stack([p1, p2]), np.stack([x1, x2]), dt)
    one = moving_load_response(track, [0.0], p1, x1, dt)
    two = moving_load_response(track, [0.0], p2, x2, dt)
    np.testing.assert_allclose(both, one + two, rtol=0, atol=1e-12 * np.abs(both).max())


def test_converges_in_dt_at_second_order(track: TrackParameters) -> None:
    v, a, b = 40.0, -2 * track.d, 2 * track.d
    maxima = []
    for dt in (1e-4, 5e-5, 2.5e-5, 1.25e-5):
        n = int(round((b - a) / v / dt)) + 1
        t = dt * np.arange(n)
        w = moving_load_response(track, [0.0], np.sin(2 * np.pi * 772 * t), a + v * t, dt)
        maxima.append(np.abs(w).max())
    errors = np.abs(np.diff(maxima))
    assert errors[0] > 3 * errors[1] > 9 * errors[2]
    assert errors[-1] < 1e-3 * maxima[-1]


def test_bad_input(track: TrackParameters) -> None:
    with pytest.raises(ValueError, match="same shape"):
        moving_load_response(track, [0.0], np.ones(10), np.zeros(11), 1e-4)
    with pytest.raises(ValueError, match="dt"):
        moving_load_response(track, [0.0], np.ones(10), np.zeros(10), 0.0)
    with pytest.raises(ValueError, match="finite"):
        moving_load_response(track, [0.0], np.full(10, np.nan), np.zeros(10), 1e-4)
