"""Temporal Green's functions: causality, the shear-wave start, static area, convergence in df, decay."""

from __future__ import annotations

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.green import Band, green_from_receptance, green_function, receptance_with_static, shear_wave_jump

DT = 2.5e-5


@pytest.fixture(scope="module")
def setup(track: TrackParameters):
    pts = np.array([0.0, track.d / 2, -6 * track.d])
    band = Band()
    receptance = receptance_with_static(track, pts, pts, band.frequencies)
    t = np.arange(0, 0.4, DT)
    return band, receptance, t, green_from_receptance(receptance, band, t)


def test_full_inverse_transform_vanishes_before_the_impulse(setup) -> None:
    """(1/2pi) int R exp(j w t) dw at t < 0 is (g_cos - g_sin)/2: zero iff R is a causal response."""
    band, receptance, t, g = setup
    sine = np.sin(2 * np.pi * np.outer(t, band.frequencies)) * band.weights
    g_sin = -(sine @ receptance.imag.reshape(band.frequencies.size, -1)).reshape(g.shape)
    acausal = 0.5 * (g - g_sin)  # value of the full inverse transform at -t
    before = t > 2e-3  # t = 0 itself carries the band-limited shear-wave step
    assert np.max(np.abs(acausal[before])) < 5e-3 * np.max(np.abs(g))
    # a wrong wave branch or sign would put a whole mirrored response there instead
    assert np.max(np.abs(g)) > 100 * np.max(np.abs(acausal[before]))


def test_starts_with_the_shear_wave_jump(setup, track: TrackParameters) -> None:
    _, _, _, g = setup
    assert g[0, 0, 0] == pytest.approx(shear_wave_jump(track), rel=0.01)  # band-limited: 0.5 % low
    # 6 spans away nothing has arrived yet; the band limit (2200 Hz) leaves a 0.3 % leak at t = 0
    assert abs(g[0, 0, 2]) < 5e-3 * g[0, 0, 0]


def test_area_equals_static_flexibility(setup) -> None:
    _, receptance, t, g = setup
    area = DT * (g.sum(axis=0) - 0.5 * g[0])
    np.testing.assert_allclose(area, receptance[0].real, rtol=1e-5, atol=1e-6 * receptance[0].real.max())


def test_paper_shapes(setup) -> None:
    """Fig. 6-9: the point function peaks at ~8.2 um/(N s); 6 spans away it is 20 x smaller and delayed."""
    _, _, t, g = setup
    assert 7.5e-6 < g[:, 0, 0].max() < 9e-6
    far = np.abs(g[:, 0, 2])
    assert far.max() < g[:, 0, 0].max() / 15
    assert t[np.argmax(far)] > t[np.argmax(g[:, 0, 0])]


def test_converged_in_frequency_step(track: TrackParameters) -> None:
    t = np.arange(0, 0.2, DT)
    coarse = green_function(track, [0.0], [0.0, -6 * track.d], t, Band(df=1.0))
    fine = green_function(track, [0.0], [0.0, -6 * track.d], t, Band(df=0.5))
    assert np.max(np.abs(fine - coarse)) < 1e-4 * np.max(np.abs(fine))


def test_decays_within_the_kernel_memory(setup) -> None:
    _, _, t, g = setup
    peak = np.max(np.abs(g))
    assert np.max(np.abs(g[t > 0.1])) < 1e-3 * peak
    assert np.max(np.abs(g[t > 0.035])) < 1e-2 * peak


def test_band_validation() -> None:
    with pytest.raises(ValueError, match="multiple"):
        Band(f_max=2200.0, df=0.7)
    with pytest.raises(ValueError, match="f_max > 0"):
        Band(f_max=-1.0)
