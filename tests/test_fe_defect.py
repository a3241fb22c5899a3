"""The FE reference with local defects (railgreen.fe_newmark): its limits (factors 1, a gap never closed, a gap of 0 in
compression), static equilibrium, the hanging sleeper's impact and the converged joint solve. Coarse meshes and short
runs: these check the FE model against itself, not its convergence (benchmarks/fe_defect_convergence.py)."""

from __future__ import annotations

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.coupled import HalfBogie
from railgreen.fe_newmark import SLEEPER_OUTPUTS, build_fe_newmark, simulate_moving_load_fe, simulate_vehicle_fe
from railgreen.track import Defect

DT, SPEED, LOAD = 2.5e-5, 40.0, 1e5  # s, m/s, N
MESH = {"n_bays": 20, "per_bay": 8}  # 14 m of rail, 87 mm elements
OUTPUTS = ("w", "w_obs", *SLEEPER_OUTPUTS)


def _moving_load(track: TrackParameters, defects: tuple[Defect, ...], steps: int = 600, x0: float = -1.0,
                 speed: float = SPEED, ripple: float = 0.3) -> dict[str, np.ndarray]:
    """100 kN with a 200 Hz ripple of ripple x 100 kN, moving from x0, static start; three sleepers around 0.349 m."""
    t = DT * np.arange(steps)
    forces = LOAD * (1 + ripple * np.sin(2 * np.pi * 200 * t))
    sleepers = np.array([-0.5, 0.5, 1.5]) * track.d
    return simulate_moving_load_fe(track, forces, x0 + speed * t, DT, defects=defects, observers=[0.0, 0.2],
                                   sleepers=sleepers, static_start=True, **MESH)


def test_defect_with_factors_one_and_no_gap_is_the_intact_track_bit_for_bit(track: TrackParameters) -> None:
    """The same matrices and the same steps: nothing may differ, for prescribed loads and the half bogie."""
    intact, same = _moving_load(track, ()), _moving_load(track, (Defect(0.5 * track.d),))
    for name in OUTPUTS:
        np.testing.assert_array_equal(same[name], intact[name])
    bogie = HalfBogie(x0=0.2)
    runs = [simulate_vehicle_fe(track, bogie, 0.004, dt=DT, defects=d, sleepers=[0.5 * track.d], **MESH)
            for d in ((), (Defect(0.5 * track.d, pad_factor=1.0, ballast_factor=1.0),))]
    for name in ("F", "w", "z", *SLEEPER_OUTPUTS):
        np.testing.assert_array_equal(runs[1][name], runs[0][name])


def test_gap_larger_than_any_motion_is_ballast_factor_zero(track: TrackParameters) -> None:
    """A gap never closed carries nothing: the track is that of a ballast scaled by 0 (the same K, C, M; the hanging
    sleeper's force stays exactly 0, so the steps are the same to the bit)."""
    hanging = _moving_load(track, (Defect(0.5 * track.d, gap=0.1),))
    assert hanging["z_sleeper"][:, 1].max() < 0.01  # the sleeper stays far from its 0.1 m gap
    np.testing.assert_array_equal(hanging["Q_ballast"][:, 1], 0.0)
    no_ballast = _moving_load(track, (Defect(0.5 * track.d, ballast_factor=0.0),))
    for name in OUTPUTS:
        np.testing.assert_array_equal(hanging[name], no_ballast[name])


def test_gap_zero_in_compression_is_the_intact_sleeper(track: TrackParameters) -> None:
    """gap = 0 under a load that keeps the sleeper pressing its ballast: the unilateral force is the intact linear
    ballast, solved as an external force instead of inside K and C. The same linear equations arranged otherwise:
    they differ by rounding amplified by the Newmark matrix's conditioning, far below 1e-9 of each peak."""
    slow = {"speed": 2.0, "x0": 0.2}  # the load stays over the sleeper: no uplift wave reaches it
    intact = _moving_load(track, (), **slow)
    assert intact["z_sleeper"][:, 1].min() > 0 and intact["Q_ballast"][:, 1].min() > 0  # the premise
    gap_zero = _moving_load(track, (Defect(0.5 * track.d, gap=0.0),), **slow)
    for name in OUTPUTS:
        np.testing.assert_allclose(gap_zero[name], intact[name], rtol=0, atol=1e-9 * np.abs(intact[name]).max())
    bogie = HalfBogie(x0=0.3)  # the contacts and the hanging sleeper solved together
    runs = [simulate_vehicle_fe(track, bogie, 0.004, dt=DT, defects=d, sleepers=[0.5 * track.d], **MESH)
            for d in ((), (Defect(0.5 * track.d, gap=0.0),))]
    assert runs[0]["Q_ballast"].min() > 0
    for name in ("F", "w", *SLEEPER_OUTPUTS):
        np.testing.assert_allclose(runs[1][name], runs[0][name], rtol=0, atol=1e-9 * np.abs(runs[0][name]).max())


def test_static_rail_seat_and_ballast_forces_sum_to_the_load(track: TrackParameters) -> None:
    """Static equilibrium of the free-ended rail with a weak pad, a weak ballast, no ballast, a hanging sleeper that
    lands and one that does not: the rail-seat forces and the ballast forces each sum to the load (to the Cholesky
    solve's residual, ~1e-16 of K u per row: 1e-9 of the load is far above it)."""
    d = track.d
    defects = (Defect(0.5 * d, pad_factor=0.5), Defect(-0.5 * d, ballast_factor=0.3), Defect(1.5 * d, ballast_factor=0),
               Defect(-1.5 * d, gap=5e-5), Defect(2.5 * d, gap=5e-3))
    model = build_fe_newmark(track, dt=DT, defects=defects, **MESH)
    model.start_static(np.array([0.1, -0.9]), np.array([LOAD, 0.5 * LOAD]))
    every = np.arange(model.mesh.n_bays)
    out = model.sleeper_outputs(every)
    for name in ("Q_pad", "Q_ballast"):
        assert out[name].sum() == pytest.approx(1.5 * LOAD, rel=1e-9)
    landed, open_ = model.hanging
    assert out["z_sleeper"][landed.index] > landed.gap and model.ballast_forces[0] > 0
    assert out["z_sleeper"][open_.index] < open_.gap and model.ballast_forces[1] == 0


def test_hanging_sleeper_lands_with_the_damper_impact_and_the_forces_converge(track: TrackParameters) -> None:
    """A load running onto a sleeper hanging 0.3 mm: at every step the solved ballast force is the unilateral law of
    the state it leads to (the joint solve converged: to rounding of the ~1e5 N force), and at the landing the damper's
    force is part of it (the sleeper arrives moving down)."""
    sleeper = Defect(0.5 * track.d, gap=3e-4)
    model = build_fe_newmark(track, dt=DT, defects=(sleeper,), **MESH)
    (hanging,) = model.hanging
    x = -1.5 + SPEED * DT * np.arange(1500)
    model.start_static(x[:1], np.array([LOAD]))
    forces, states = [], []
    for position in x[1:]:
        model.step(np.array([position]), np.array([LOAD]))
        forces.append(model.ballast_forces[0])
        states.append((model.u[hanging.dof], model.v[hanging.dof]))
    forces = np.array(forces)
    law = np.array([hanging.force(z, vz) for z, vz in states])
    np.testing.assert_allclose(forces, law, rtol=0, atol=1e-9 * forces.max())
    first = int(np.argmax(forces > 0))
    assert first > 0, "the sleeper starts off its ballast"
    z, vz = states[first]
    assert vz > 0 and hanging.damping * vz > 0.1 * forces[first]  # the impact: the damper's share at re-contact
    assert 1 <= model.iterations <= 10


def test_defects_off_the_sleepers_or_the_rail_are_refused(track: TrackParameters) -> None:
    with pytest.raises(ValueError, match="nearest are at 0.349 m and 1.047 m"):
        build_fe_newmark(track, defects=(Defect(0.5),), **MESH)
    with pytest.raises(ValueError, match="off the FE rail"):
        build_fe_newmark(track, defects=(Defect(10.5 * track.d),), **MESH)
    with pytest.raises(ValueError, match="forces and positions"):
        simulate_moving_load_fe(track, np.ones(3), np.ones(4), **MESH)


def test_contacts_and_several_hanging_sleepers_are_solved_together(track: TrackParameters) -> None:
    """Two spring contacts (F = k_c (base - w), the wheels riding 1 mm into the rail) over three hanging sleepers:
    after every step the contact forces and the ballast forces are their laws of the state the step led to (the
    joint solve converged, to rounding of the ~1e5 N forces)."""
    d, contact_stiffness = track.d, 1e9  # N/m
    defects = tuple(Defect(s * d, gap=g) for s, g in ((-1.5, 0.0), (-0.5, 2e-4), (0.5, 1e-4)))
    model = build_fe_newmark(track, dt=DT, defects=defects, **MESH)
    base = np.full(2, 1e-3)  # m
    touched = np.zeros(3, dtype=bool)

    def springs(w_free: np.ndarray, compliance: np.ndarray) -> np.ndarray:
        return np.linalg.solve(np.eye(2) / contact_stiffness + compliance, base - w_free)

    for k in range(600):
        positions = -1.0 + SPEED * DT * k - np.array([0.0, 0.8])
        forces, w = model.contact_step(positions, springs)
        np.testing.assert_allclose(forces, contact_stiffness * (base - w), rtol=0, atol=1e-9 * LOAD)
        law = [s.force(model.u[s.dof], model.v[s.dof]) for s in model.hanging]
        np.testing.assert_allclose(model.ballast_forces, law, rtol=0, atol=1e-9 * LOAD)
        touched |= model.ballast_forces > 0
    assert touched.all() and 2 <= model.iterations <= 20, (touched, model.iterations)
