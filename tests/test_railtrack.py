"""RailTrackModel: the rail FMU's rules in Python (the C twin is checked against it in test_native.py)."""

from __future__ import annotations

import numpy as np
import pytest

from railgreen import TrackParameters
from railgreen.far_field import FarField
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import build_kernel
from railgreen.railtrack import STATE_HEADER, RailTrackModel, Refused, ValueKept
from railgreen.receptance import static_receptance


@pytest.fixture(scope="module")
def kernel(track: TrackParameters):
    return build_kernel(track, KernelSettings(dt=2e-4, memory=0.1))[0]


def _moving(model: RailTrackModel, steps: int, k0: int = 0) -> list[float]:
    out = []
    for k in range(k0, k0 + steps):
        model.set_real("F", 0, 1.0 + 0.5 * np.sin(0.4 * k))
        model.set_real("x", 0, 0.01 * k)
        model.step(k * model.kernel.dt, model.kernel.dt)
        out.extend(model.outputs())
    return out


def test_initialization_shows_the_start_and_steps_keep_it(kernel, track: TrackParameters) -> None:
    model = RailTrackModel(kernel, 1, observers=(1.0,), initial_positions=(0.3,))
    model.set_real("F", 0, 2.0)  # initialization mode: the outputs are the static start under these values
    static = static_receptance(track, [0.3, 1.0], [0.3]) @ np.array([2.0])
    np.testing.assert_allclose(model.outputs(), static, rtol=2e-4)
    model.exit_initialization()
    model.step(0.0, 3 * kernel.dt)
    np.testing.assert_allclose(model.outputs(), static, rtol=2e-4)


def test_fixed_parameters_only_before_initialization_ends(kernel) -> None:
    model = RailTrackModel(kernel, 1, observers=(1.0,))
    model.set_flag("cross_coupling", False)
    model.set_real("x_obs", 0, 2.0)
    model.exit_initialization()
    with pytest.raises(Refused, match="cross_coupling is a fixed parameter"):
        model.set_flag("cross_coupling", True)
    with pytest.raises(Refused, match=r"x_obs\[1\] is a fixed parameter"):
        model.set_real("x_obs", 0, 3.0)
    assert model.flags["cross_coupling"] is False and model.values["x_obs"] == [2.0]


@pytest.mark.parametrize(("name", "value", "why"), [("F", np.nan, "is not finite"), ("x", 1e300, r"is beyond \+-1e\+09"),
                                                   ("v", -np.inf, "is not finite")])
def test_a_value_not_taken_is_kept_and_refuses_the_next_step(kernel, name: str, value: float, why: str) -> None:
    model = RailTrackModel(kernel, 1)
    model.exit_initialization()
    before = model.values[name][0]
    with pytest.raises(ValueKept, match=why):
        model.set_real(name, 0, value)
    assert model.values[name][0] == before
    with pytest.raises(Refused, match=f"step at t = 0.5 refused: {name}"):
        model.step(0.5, kernel.dt)
    model.step(0.5, kernel.dt)  # the refusal is reported once


def test_step_rules(kernel) -> None:
    model = RailTrackModel(kernel, 1)
    for step, message in [(1.5 * kernel.dt, "integer multiple"), (-kernel.dt, "integer multiple"),
                          (1.7976931348623157e308, "exceeds the longest step")]:
        with pytest.raises(Refused, match=message):
            model.step(0.0, step)
    model.set_flag("delayed_inputs", True)
    with pytest.raises(Refused, match="exactly the kernel time step"):
        model.step(0.0, 2 * kernel.dt)
    model.step(0.0, kernel.dt)


def test_state_bytes_round_trip_and_refusals(kernel) -> None:
    model = RailTrackModel(kernel, 2, observers=(0.5,))
    _moving(model, 7)
    blob = model.to_bytes()
    first = _moving(model, 5, 7)
    model.restore(blob)
    assert _moving(model, 5, 7) == first
    other = RailTrackModel(kernel, 2, observers=(0.5,))
    other.restore(blob)
    assert _moving(other, 5, 7) == first
    far_values = FarField(kernel, 2, 3).size()  # the fast method's pole states: 2 sources, 2 contacts + 1 observer
    assert len(blob) == STATE_HEADER.size + 8 * (2 * 2 * kernel.n_lags + 10 * 2 + 1 + far_values)
    damaged = {"magic": b"x" + blob[1:], "bytes, expected": blob[:-8],
               "non-finite": blob[:-8] + np.array([np.nan]).tobytes()}
    for message, data in damaged.items():
        with pytest.raises(Refused, match=message):
            other.restore(data)
    for other_model in (RailTrackModel(kernel, 2, observers=(0.7, 0.8)),
                        RailTrackModel(kernel, 2, observers=(0.5,), method="exact")):
        other_model.exit_initialization()
        header, values = other_model._layout()
        padded = blob[: header + 8 * values] + bytes(max(0, header + 8 * values - len(blob)))  # the size it expects
        with pytest.raises(Refused, match="another kernel, method or number of contacts"):
            other_model.restore(padded)
    assert _moving(other, 5, 7) != first  # the refusals left `other` where it was (after its own 5 steps)


def test_delayed_mode_restarts_from_inputs_set_after_initialization(kernel) -> None:
    """A master that sets the inputs only after initialization: the first step starts from those."""
    late, early = RailTrackModel(kernel, 1), RailTrackModel(kernel, 1)
    for model in (late, early):
        model.set_flag("delayed_inputs", True)
    early.set_real("F", 0, 5.0)
    early.exit_initialization()
    late.exit_initialization()
    late.set_real("F", 0, 5.0)
    for model in (late, early):
        model.step(0.0, kernel.dt)
    np.testing.assert_array_equal(late.outputs(), early.outputs())
