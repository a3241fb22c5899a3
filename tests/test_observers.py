"""The observers' velocity, acceleration and bending moment (v_obs, a_obs, M_obs) of the RailTrack FMU: statics, both
runtimes alike (outputs and states), FMI 3.0 as FMI 2.0, each quantity's stream evaluated only when read (the same
values as reading everything), and the refusals of the option."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmu_runner import run
from test_sleepers import (CACHE, COARSE, EQUAL, LOAD, STEPS, assert_runtimes_agree_and_swap_states, sleeper_outputs,
                           sleepers_at)

from railgreen.build import build_railtrack_fmu
from railgreen.kernel import (NEAR_BAND_QUANTITIES, OBSERVER_QUANTITIES, SLEEPER_QUANTITIES, TIME_DERIVATIVES,
                              GreenKernel)
from railgreen.kernel_build import NEAR_FIELD, _lag_derivative, cached_kernel, near_field_correction
from railgreen.railtrack import RailTrackModel
from railgreen.track import TrackParameters

FLOAT32_EPS = float(np.finfo(np.float32).eps)  # the kernel tables are stored in float32


def observers_of(track: TrackParameters) -> tuple[float, ...]:
    """Midspan, a quarter span and a sleeper (where M jumps: the observer reads the limit from the right)."""
    return (0.0, track.d / 4, track.d / 2)


def observer_outputs(observers: int) -> list[str]:
    """The FMI 2.0 names of the observer quantities, in the model's order."""
    return [f"{quantity}_obs[{k + 1}]" for quantity in OBSERVER_QUANTITIES for k in range(observers)]


@pytest.fixture(scope="module")
def kernels(track: TrackParameters) -> dict[str, GreenKernel]:
    """The coarse kernels of w and of each observer quantity (cached: ~25 s each the first time, then read)."""
    return {q: cached_kernel(track, dataclasses.replace(COARSE, quantity=q), CACHE)[0] for q in ("w", *OBSERVER_QUANTITIES)}


def standing(kernels: dict[str, GreenKernel], track: TrackParameters, method: str, steps: int) -> np.ndarray:
    """(w, v, a, M) at the observers (rows) under LOAD at x = 0, in static equilibrium from the start, after steps."""
    observers = observers_of(track)
    model = RailTrackModel(kernels["w"], 1, observers, method=method,
                           observer_kernels=tuple(kernels[q] for q in OBSERVER_QUANTITIES))
    model.set_real("F", 0, LOAD)
    for k in range(steps):
        model.step(k * COARSE.dt, COARSE.dt)
    return model.outputs()[1:].reshape(4, len(observers))


def test_a_standing_load_moves_nothing_and_bends_the_rail_by_the_kernels_static_moment(
        track: TrackParameters, kernels: dict[str, GreenKernel]) -> None:
    """LOAD standing at x = 0 for ever: M_obs is the M kernel's static sum (all lags) times LOAD, v_obs = a_obs = 0.

    Error model. Exact method: v's and a's kernels are lag derivatives whose static sums are 0 before the tables are
    rounded to float32, so each sum is off by at most n_lags rounding errors of the largest lag's value, eps32 / 2 of
    it (measured: 7e-4 of that bound); M is the table sum itself, to float64 rounding. Fast method: the lags past L
    are the far field's poles, each off by at most the fit error (metadata: of the kernel's peak), so M may differ
    from the table sum by n_lags fit errors (measured: 7e-6 of the static moment; the bound: 0.14); v and a
    are not tested here: the fit does not keep their static sums at 0 (measured at a quarter span, a node midpoint:
    v 2.6e-5 m/s, a 0.55 m/s2, 7e-4 and 4e-4 of their peaks under this load moving at 40 m/s; 1e-7 elsewhere)."""
    observers = np.array(observers_of(track))
    lags = np.arange(COARSE.n_lags)

    def table(quantity: str) -> np.ndarray:  # (n_obs, lags): the kernel at the observers for a load at 0, per N
        return kernels[quantity].evaluate(observers[:, None], np.zeros((1, 1)), lags).reshape(observers.size, -1)

    static_moment = LOAD * table("M").sum(axis=1)
    for method, steps in (("exact", 3), ("fast", 3)):
        w, v, a, moment = standing(kernels, track, method, steps)
        far_error = kernels["M"].metadata["far_field"]["max_error_over_peak"] if method == "fast" else 1e-12
        assert np.max(np.abs(moment - static_moment)) <= COARSE.n_lags * far_error * np.abs(static_moment).max()
        if method == "exact":
            for quantity, values in (("v", v), ("a", a)):
                bound = COARSE.n_lags * FLOAT32_EPS / 2 * LOAD * np.abs(table(quantity)).max()
                assert np.max(np.abs(values)) <= bound, quantity
    assert moment[0] > 0 > moment[2]  # sagging under the load, hogging over the next sleeper


def test_a_sleeper_observer_reads_the_moment_from_the_right(track: TrackParameters,
                                                            kernels: dict[str, GreenKernel]) -> None:
    """The variable's description: an observer exactly at a sleeper reads M's limit from larger x (the table's bay
    to the right); the jump (the support's point moment) is 0.7 % of the moment under the load, far above the cubic
    interpolation's change over 1e-7 m."""
    at, right, left = (LOAD * kernels["M"].evaluate(np.array([[x]]), np.zeros((1, 1)), np.arange(COARSE.n_lags)).sum()
                       for x in (track.d / 2, track.d / 2 + 1e-7, track.d / 2 - 1e-7))
    under = LOAD * kernels["M"].evaluate(np.zeros((1, 1)), np.zeros((1, 1)), np.arange(COARSE.n_lags)).sum()
    assert abs(at - right) <= 1e-6 * abs(under) < 1e-3 * abs(under) <= abs(at - left)


@pytest.fixture(scope="module")
def fmus(track: TrackParameters, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Two contacts, three observers reading v, a, M and two sleepers (the two kinds of quantity streams, of
    different sizes): FMI 2.0 in both runtimes, FMI 3.0 native."""
    tmp = tmp_path_factory.mktemp("observers")
    builds = {"python": ("python", 2), "native": ("native", 2), "fmi3": ("native", 3)}
    return {name: build_railtrack_fmu(contacts=2, observers=observers_of(track), sleepers=sleepers_at(track, -1, 0),
                                      observer_quantities=("M", "v", "a"), out=tmp / name / "RailTrack.fmu",
                                      settings=COARSE, cache_dir=CACHE, progress=False, runtime=runtime, fmi=fmi)
            for name, (runtime, fmi) in builds.items()}


OUTPUTS = ["w[1]", "w_obs[2]", *sleeper_outputs(2), *observer_outputs(3)]


def test_both_runtimes_give_the_same_observer_quantities_and_swap_states(fmus: dict) -> None:
    """The moving two-contact run (fmu_runner.moving_steps): every output alike in both runtimes, and a state
    serialized by either runtime continued by the other."""
    assert all(summary["problems"] == [] and summary["observer_quantities"] == list(OBSERVER_QUANTITIES)
               for summary in fmus.values())
    assert_runtimes_agree_and_swap_states(fmus, OUTPUTS)


def test_fmi3_observer_arrays_give_the_fmi2_values(fmus: dict) -> None:
    """FMI 3.0 arrays v_obs, a_obs, M_obs sized by n_observers: the FMI 2.0 FMU's values, and its states round trip."""
    arrays = ("w", "w_obs", *SLEEPER_QUANTITIES, *(q + "_obs" for q in OBSERVER_QUANTITIES))
    three = run("fmi3_drive", fmu=fmus["fmi3"]["fmu"], dt=COARSE.dt, steps=STEPS, arrays=arrays, values=2 + 3 + 6 + 9)
    names = ["w[1]", "w[2]", "w_obs[1]", "w_obs[2]", "w_obs[3]", *sleeper_outputs(2), *observer_outputs(3)]
    two = np.array(run("two_contacts", fmu=fmus["native"]["fmu"], dt=COARSE.dt, steps=STEPS, outputs=names)["outputs"])
    assert np.max(np.abs(np.array(three["outputs"]) - two)) <= EQUAL * np.max(np.abs(two))
    assert three["again_equal"] and three["other_equal"]


def test_reading_one_quantity_gives_the_values_of_reading_all(fmus: dict) -> None:
    """Each quantity stream is evaluated only when one of its outputs is read: reading M_obs[2] alone each step gives
    the bits of reading every output (the streams advance alike; an evaluation changes no state), in both runtimes."""
    for runtime in ("python", "native"):
        alone = run("two_contacts", fmu=fmus[runtime]["fmu"], dt=COARSE.dt, steps=STEPS, outputs=["M_obs[2]"])
        every = run("two_contacts", fmu=fmus[runtime]["fmu"], dt=COARSE.dt, steps=STEPS, outputs=OUTPUTS)
        column = OUTPUTS.index("M_obs[2]")
        np.testing.assert_array_equal(alone["outputs"], np.array(every["outputs"]).reshape(STEPS, -1)[:, column])


def test_the_model_evaluates_a_quantity_stream_only_when_read(track: TrackParameters,
                                                              kernels: dict[str, GreenKernel]) -> None:
    """RailTrackModel.output reads one stream: the other streams' values stay unevaluated for that state."""
    model = RailTrackModel(kernels["w"], 1, observers_of(track),
                           observer_kernels=tuple(kernels[q] for q in OBSERVER_QUANTITIES))
    model.set_real("F", 0, LOAD)
    model.step(0.0, COARSE.dt)
    moment = model.output(1 + 3 + 2 * 3)  # M_obs[1]: after w (contact, 3 observers), v_obs, a_obs
    assert [values is not None for values in model._values] == [False, False, False, True]
    assert moment == model.outputs()[1 + 3 + 2 * 3]


def test_bad_observer_quantities_are_refused(tmp_path) -> None:
    """One line naming the option and the value, before any kernel is built."""
    with pytest.raises(ValueError, match="--observer-quantities: 'w' is not one of v, a, M"):
        build_railtrack_fmu(observers=(0.0,), observer_quantities=("v", "w"), out=tmp_path / "R.fmu")
    with pytest.raises(ValueError, match="--observer-quantities M needs --observers: there is no observer"):
        build_railtrack_fmu(observer_quantities=("M",), out=tmp_path / "R.fmu")
    with pytest.raises(ValueError, match="a quantity named twice"):
        build_railtrack_fmu(observers=(0.0,), observer_quantities=("M", "M"), out=tmp_path / "R.fmu")


def test_the_near_band_is_the_rail_velocitys_alone(track: TrackParameters) -> None:
    """The v and a kernels and Q_pad's (through its pad damper) take the near band (by default the widest dt allows,
    on the df grid: 0.9 of 5 kHz for COARSE's 100 us) and their own cache keys; w, M and the other sleeper kernels
    ignore it and keep theirs; Q_pad's near correction is its damper's, c_pad times v's; a convolves twice the near
    lags exactly; a near band outside f_max .. 0.9 Nyquist is refused naming the setting."""
    h = track.content_hash()
    for quantity in ("w", "M", "Q_ballast", "z_sleeper"):
        plain = dataclasses.replace(COARSE, quantity=quantity)
        assert plain.near_band is None
        assert dataclasses.replace(plain, near_f_max=3000.0).content_hash(h) == plain.content_hash(h)
    distance = np.array([0.0, 0.05])
    np.testing.assert_array_equal(
        near_field_correction(track, dataclasses.replace(COARSE, quantity="Q_pad"), distance),
        track.c_rz * near_field_correction(track, dataclasses.replace(COARSE, quantity="v"), distance))
    for quantity in NEAR_BAND_QUANTITIES:
        rate = dataclasses.replace(COARSE, quantity=quantity)
        assert rate.near_band == 4500.0
        assert dataclasses.replace(rate, near_f_max=3000.0).content_hash(h) != rate.content_hash(h)
    near_lags = {q: dataclasses.replace(COARSE, quantity=q).near_lags for q in TIME_DERIVATIVES}
    assert near_lags["a"] == 2 * near_lags["v"]
    assert not np.any(near_field_correction(track, COARSE, np.array([0.0, 0.1])))  # w: no correction
    beyond = near_field_correction(track, dataclasses.replace(COARSE, quantity="v"), np.array([2 * NEAR_FIELD, 1.0]))
    assert beyond.shape == (COARSE.n_lags, 2) and not np.any(beyond)
    for bad in (1000.0, 6000.0):
        with pytest.raises(ValueError, match=f"near_f_max must be a band from f_max .* got {bad!r}"):
            dataclasses.replace(COARSE, quantity="v", near_f_max=bad)


@pytest.mark.parametrize("order", [2, 3])
def test_a_lag_derivative_differentiates_within_its_truncation_error(order: int) -> None:
    """sin(omega t) sampled at dt, differentiated along the lags: from lag `order` on (no sample before lag 0 enters)
    and before the last lag (it takes the static remainder), off by at most the backward difference's truncation
    error, omega^3 dt^2 / 3 for order 2 and omega^4 dt^3 / 4 for order 3 (v and a: at 2 kHz and 25 us, 3.3 % and
    0.8 % of the derivative)."""
    dt, omega = 2.5e-5, 2 * np.pi * 2000.0
    t = dt * np.arange(400)
    derivative = _lag_derivative(np.sin(omega * t)[:, None], dt, order)[order:-1, 0]
    bound = {2: omega**3 * dt**2 / 3, 3: omega**4 * dt**3 / 4}[order]
    error = np.abs(derivative - omega * np.cos(omega * t[order:-1]))
    assert error.max() <= bound * (1 + 1e-6)
    assert error.max() >= 0.5 * bound  # the bound is the error's size, not a loose one
