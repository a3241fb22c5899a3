"""The rail's bending moment (response "M", sagging positive): against the FE model, statics, the Euler-Bernoulli
limit and its kernel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.fe_track import fe_moment
from railgreen.free_rail import beam_on_foundation_receptance
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.receptance import STATIC_HZ, static_receptance, vertical_receptance
from railgreen.supports import support_stiffness

ROOT = Path(__file__).resolve().parents[1]
COARSE_M = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ, quantity="M")
#: the FE mesh's elements per span (docs/kernel.md also shows 32: not yet asymptotic near a sleeper at 772 Hz)
MESHES = (64, 128)
FE_FREQUENCIES = np.array([0.0, 148.0, 772.0, 2000.0])  # Hz: statics, the track's resonance, pinned-pinned, the top


def _smeared_stiffness(track: TrackParameters) -> float:
    """The support's static vertical stiffness per length, N/m^2."""
    return float(support_stiffness(track, np.array([2 * np.pi * STATIC_HZ]))[0, 1, 1].real / track.d)


def _euler_winkler_moment(track: TrackParameters) -> float:
    """F / (4 beta), beta = (k / (4 E I))^(1/4): the Euler-Bernoulli beam on a Winkler foundation, N m/N."""
    return 0.25 * (4 * track.bending_stiffness / _smeared_stiffness(track)) ** 0.25


def _moment(track: TrackParameters, x: float, xi: float, f_hz: np.ndarray) -> np.ndarray:
    """railgreen's moment at x for a force at xi, f = 0 meaning statics (its real part at STATIC_HZ): (nf,) N m/N."""
    moment = vertical_receptance(track, [x], [xi], np.where(f_hz == 0, STATIC_HZ, f_hz), response="M")[:, 0, 0]
    return np.where(f_hz == 0, moment.real, moment)


@pytest.mark.parametrize("receiver", ["beside the load", "left of a sleeper", "right of a sleeper"])
def test_fe_moment_converges_to_railgreen(track: TrackParameters, receiver: str) -> None:
    """The FE element moment at its midpoint is O(h^2) off the exact one, so its difference d(h) from railgreen must
    shrink with the element (to at most 0.35 of it when h halves; 0.25 asymptotically, measured 0.16-0.26) and the
    Richardson-extrapolated difference (4 d(h/2) - d(h)) / 3 vanish to the next order: below 5e-4 of the moment
    under the load (measured <= 1.6e-4; d(h/2) itself is 0.5-3e-3 of it at 772-2000 Hz). Source at midspan; the
    sleeper at d/2 makes the moment jump (its point moment), so both sides are checked."""
    differences = []
    for per_bay in MESHES:
        h = track.d / per_bay
        x = {"beside the load": h / 2, "left of a sleeper": track.d / 2 - h / 2,
             "right of a sleeper": track.d / 2 + h / 2}[receiver]
        fe = fe_moment(track, x, 0.0, FE_FREQUENCIES, n_bays=80, per_bay=per_bay)
        differences.append(fe - _moment(track, x, 0.0, FE_FREQUENCIES))
    coarse, fine = differences
    under_load = np.abs(_moment(track, 0.0, 0.0, FE_FREQUENCIES))
    np.testing.assert_array_less(np.abs(fine), 0.35 * np.abs(coarse))
    np.testing.assert_array_less(np.abs(4 * fine - coarse) / 3, 5e-4 * under_load)


def test_moment_is_mirror_even_and_the_sector_agrees(track: TrackParameters) -> None:
    """M(-x, -xi) = M(x, xi) (the moment is even under the mirror; the two sides use different code paths), and the
    paper's 60-sleeper sector (a dense solve, no scattering) agrees with the periodic track to its truncation
    (measured 2.5e-3 of the largest |M| at 2.2 kHz, as for w: docs/kernel.md)."""
    points = np.array([0.0, 0.1, 0.3, 0.5, -1.3, 2.9, -4.2])
    f = np.array([10.0, 148.0, 772.0, 2200.0])
    periodic = vertical_receptance(track, points, points, f, response="M")
    mirrored = vertical_receptance(track, -points, -points, f, response="M")
    np.testing.assert_allclose(mirrored, periodic, rtol=0, atol=1e-12 * np.abs(periodic).max())
    sector = vertical_receptance(track, points, points, f, n_sleepers=60, response="M")
    peak = np.abs(periodic).max(axis=(1, 2), keepdims=True)
    np.testing.assert_array_less(np.abs(sector - periodic) / peak, 5e-3)


def test_static_moment_obeys_statics(track: TrackParameters) -> None:
    """A downward force sags the rail under it (M > 0); no load acts between it and the next sleepers, so the moment
    is linear there with slope -/+ F/2 (the shear each side, by symmetry): exactly, to the receptance's rounding."""
    x = np.array([-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3])
    moment = static_receptance(track, x, [0.0], response="M")[:, 0]
    assert moment[3] > 0
    np.testing.assert_allclose(moment - moment[3], -0.5 * np.abs(x), rtol=0, atol=1e-6 * moment[3])


def test_static_moment_tends_to_euler_winkler_as_the_supports_merge(track: TrackParameters) -> None:
    """An Euler-Bernoulli rail (shear stiffness x 1e6) on vertical springs only: the smeared reference is F / (4 beta)
    exactly, and the discrete track tends to it as the sleepers close up at the same stiffness per length: its
    excess under a midspan load is second order in beta d (measured +14.7 % at the paper's beta d = 1.18, +0.18 %
    at d / 8), so it quarters when d halves (ratio 0.25 +- 0.03)."""
    vertical_only = track.replace(G=track.G * 1e6, k_rx=1e-9, k_ra=1e-9, k_bx=1e-9, h2=1e-9)
    static = np.array([2 * np.pi * STATIC_HZ])
    foundation = support_stiffness(vertical_only, static)[:, 1, 1] / vertical_only.d
    smeared = beam_on_foundation_receptance(vertical_only, [0.0], static, foundation, "M")[0, 0].real
    assert smeared == pytest.approx(_euler_winkler_moment(vertical_only), rel=1e-6)
    excess = []
    for scale in (1 / 4, 1 / 8):
        closer = vertical_only.replace(d=track.d * scale, k_rz=track.k_rz * scale, k_bz=track.k_bz * scale,
                                       c_rz=track.c_rz * scale, c_bz=track.c_bz * scale, M_s=track.M_s * scale)
        midspan = static_receptance(closer, [0.0], [0.0], response="M")[0, 0]
        excess.append(midspan / _euler_winkler_moment(closer) - 1)
    assert excess[1] > 0
    assert excess[1] / excess[0] == pytest.approx(0.25, abs=0.03)


def test_paper_track_moment_against_euler_winkler(track: TrackParameters) -> None:
    """The paper track against F / (4 beta) (measured: +13.7 % at midspan, -30.4 % over a sleeper, -1.8 % averaged
    over a bay: discreteness, beta d = 1.18; the smeared Timoshenko rail -3.2 %: shear flexibility). Bounds: the
    measured values within 1 % of F / (4 beta), to catch a change in the model, not rounding."""
    euler = _euler_winkler_moment(track)
    positions = np.linspace(-track.d / 2, track.d / 2, 21)[:-1]
    under_load = np.diag(static_receptance(track, positions, positions, response="M")) / euler - 1
    assert under_load[10] == pytest.approx(0.137, abs=0.01)  # the load at midspan
    assert under_load[0] == pytest.approx(-0.304, abs=0.01)  # over a sleeper
    assert under_load.mean() == pytest.approx(-0.018, abs=0.01)
    static = np.array([2 * np.pi * STATIC_HZ])
    foundation = support_stiffness(track, static)[:, 1, 1] / track.d
    smeared = beam_on_foundation_receptance(track, [0.0], static, foundation, "M")[0, 0].real
    assert smeared / euler - 1 == pytest.approx(-0.032, abs=0.01)


@pytest.fixture(scope="module")
def moment_kernel(track: TrackParameters):
    return cached_kernel(track, COARSE_M, ROOT / ".cache" / "kernels")[0]


def test_moment_kernel_matches_its_receptance(moment_kernel, track: TrackParameters) -> None:
    """The build's own check (random off-grid pairs, incl. near x = xi, against the direct moment receptance):
    cubic interpolation on the 0.05 m grid, measured 1.8e-4 of the peak per lag, far-field fit 1.4e-4, static
    sum 2.0e-5; bound 1e-3 as for the displacement kernel."""
    meta = moment_kernel.metadata
    assert meta["settings"]["quantity"] == "M"
    assert meta["accuracy"]["max_error_over_peak"] < 1e-3
    assert meta["far_field"]["max_error_over_peak"] < 1e-3
    assert meta["accuracy"]["static_error_over_static_peak"] < 1e-4


def test_moment_kernel_static_sum(moment_kernel, track: TrackParameters) -> None:
    """A force standing for the whole memory gives the static moment (the static tail is folded into the last lag),
    on either side of a sleeper's jump too; bound: the float32 tables' and cubic interpolation's 2e-4 of the peak."""
    x = np.array([0.0, 0.2, track.d / 2 - 0.01, track.d / 2 + 0.01, 1.7])
    xi = np.array([0.0, 0.05, -0.6])
    total = moment_kernel.evaluate(x[:, None, None], xi[None, :, None], np.arange(COARSE_M.n_lags)).sum(axis=-1)
    static = static_receptance(track, x, xi, response="M")
    np.testing.assert_allclose(total, static, rtol=0, atol=2e-4 * np.abs(static).max())


def test_displacement_kernel_key_does_not_name_the_quantity(track: TrackParameters) -> None:
    """w kernels keep their cache key (the displacement's quantity is left out of it); M has its own."""
    h = track.content_hash()
    assert KernelSettings().content_hash(h) == KernelSettings(quantity="w").content_hash(h)
    assert KernelSettings(quantity="M").content_hash(h) != KernelSettings().content_hash(h)


def test_bad_response_is_refused(track: TrackParameters) -> None:
    with pytest.raises(ValueError, match="response must be one of w, M, got 'theta'"):
        vertical_receptance(track, [0.0], [0.0], [10.0], response="theta")
    with pytest.raises(ValueError, match="elements of"):
        fe_moment(track, 0.0, 0.0, np.array([10.0]), n_bays=10, per_bay=8)
