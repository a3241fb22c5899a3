"""What the pythonfmu slaves of railgreen's models share: a model object whose refusals are logged, never
raised (a Python exception is fmi2Fatal in pythonfmu and leaves its instance unusable): the FMU's C shim
(fmi/status_shim.c) turns a call that logged an error into fmi2Error, a warning into fmi2Warning."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from ...kernel import SLEEPER_QUANTITIES, GreenKernel
from ...railtrack import Refused, ValueKept
from .adapter import state_bytes
from .quantities import QUANTITY_KERNEL_FILES


def quantity_kernels(resources: Path, quantities: tuple[str, ...], hashes: list[str],
                     fast_only: bool) -> tuple[GreenKernel, ...]:
    """The kernels of these quantities in resources/ (none where hashes is empty), each checked against the
    configuration's hash."""
    return tuple(GreenKernel.load(resources / QUANTITY_KERNEL_FILES[quantity], expected_hash=expected,
                                  fast_only=fast_only) for quantity, expected in zip(quantities, hashes))


def sleeper_kernels(resources: Path, hashes: list[str], fast_only: bool) -> tuple[GreenKernel, ...]:
    """The sleeper quantities' kernels in resources/ (:func:`quantity_kernels`; none without sleepers)."""
    return quantity_kernels(resources, SLEEPER_QUANTITIES, hashes, fast_only)


class ModelSlave(Fmi2Slave):
    """A slave over ``self.model`` (exit_initialization, step, to_bytes, restore: every rule is the model's)."""

    model = None  # set by the subclass's __init__

    def _call(self, function: Callable, *args) -> bool:
        """Run a model call; a refusal is logged as an error, a value not taken as a warning, and gives False; a
        warning the call returns (a non-empty text: it was done) is logged as a warning."""
        try:
            warning = function(*args)
        except Refused as refusal:
            self.log(str(refusal), Fmi2Status.warning if isinstance(refusal, ValueKept) else Fmi2Status.error)
            return False
        if warning:
            self.log(warning, Fmi2Status.warning)
        return True

    def exit_initialization_mode(self) -> None:
        self._call(self.model.exit_initialization)

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self._call(self.model.step, current_time, step_size)

    def _get_fmu_state(self) -> bytes:
        return self.model.to_bytes()

    def _set_fmu_state(self, state: bytes) -> None:
        self._call(self.model.restore, bytes(state))

    _fmu_state_to_bytes = staticmethod(state_bytes)
    _fmu_state_from_bytes = staticmethod(state_bytes)
