"""The kernel's band: the default band against the independent FE model where the paper's band was far off, and
the FE model's stepper that such checks use."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.fe_newmark import build_fe_newmark
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.streaming import RailStream

ROOT = Path(__file__).resolve().parents[1]
SPEED, WHEELBASES, DURATION, TAIL = 40.0, (1.8, 2.5), 0.15, 0.05  # m/s, m, s, s: examples/bogie_wave_coupling.py


def _ratios(displacements: np.ndarray, dt: float) -> np.ndarray:
    tail = displacements[int(round((DURATION - TAIL) / dt)):]
    amplitude = tail.max(axis=0) - tail.min(axis=0)
    return amplitude[1:] / amplitude[0]


def _positions(t: float) -> np.ndarray:
    return SPEED * t - np.array([0.0, *WHEELBASES])


def _forces(frequency: float, t: float) -> list[float]:
    return [np.sin(2 * np.pi * frequency * t), 0.0, 0.0]


@pytest.mark.slow
def test_bogie_coupling_at_2_khz_agrees_with_the_fe_model(track: TrackParameters) -> None:
    """Rear / front displacement amplitude, 1 N at 2 kHz on the front contact, 40 m/s (the bogie study's top row):
    the default kernel within 3 % of the FE model (64 elements a span, Newmark at 12.5 us; the paper's 2.2 kHz band
    was 25 % and 42 % off here). Measured: 0.1 % and 0.0 %."""
    kernel = cached_kernel(track, KernelSettings(), ROOT / ".cache" / "kernels")[0]
    stream = RailStream(kernel, 3, cross_coupling=True)
    stream.start([0.0] * 3, _positions(0.0), static=False)
    steps = int(round(DURATION / kernel.dt))
    ours = np.zeros((steps, 3))
    for k in range(1, steps):
        stream.advance(1)
        stream.set_inputs(_forces(2000.0, k * kernel.dt), _positions(k * kernel.dt))
        ours[k] = stream.displacements()
    fe_step = 1.25e-5
    model = build_fe_newmark(track, n_bays=120, per_bay=64, dt=fe_step)
    fe = np.zeros((int(round(DURATION / fe_step)), 3))
    for k in range(1, fe.shape[0]):
        fe[k] = model.step(_positions(k * fe_step), _forces(2000.0, k * fe_step))
    np.testing.assert_array_less(np.abs(_ratios(ours, kernel.dt) / _ratios(fe, fe_step) - 1), 0.03)


def test_fe_contact_step_is_the_step(track: TrackParameters) -> None:
    """The FE stepper's contact step (the law sees w = w_free + G F) is the step under known forces, and its
    compliance is symmetric and positive (reciprocity)."""
    first, second = (build_fe_newmark(track, n_bays=20, per_bay=8, dt=2.5e-5) for _ in range(2))
    rng = np.random.default_rng(3)
    seen = {}

    def known(w_free: np.ndarray, compliance: np.ndarray) -> np.ndarray:
        seen.update(w_free=w_free, compliance=compliance)
        return forces

    for k in range(30):
        positions = np.array([0.1 + 0.4 * k * 2.5e-5 * 40, -1.7]) + rng.uniform(-0.01, 0.01, 2)
        forces = rng.uniform(5e4, 1e5, 2)
        stepped = first.step(positions, forces)
        _, w = second.contact_step(positions, known)
        np.testing.assert_allclose(w, stepped, rtol=1e-12, atol=0)
        np.testing.assert_allclose(seen["w_free"] + seen["compliance"] @ forces, stepped, rtol=1e-12, atol=0)
    compliance = seen["compliance"]
    np.testing.assert_allclose(compliance, compliance.T, rtol=1e-10)
    assert np.all(np.linalg.eigvalsh(compliance) > 0)
    np.testing.assert_allclose(second.u, first.u, rtol=0, atol=1e-12 * np.abs(first.u).max())
