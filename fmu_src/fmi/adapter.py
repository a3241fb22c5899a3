"""pythonfmu ScalarVariables from the FMUs' variable specs (the only FMI-specific piece the slaves share)."""

from __future__ import annotations

from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.variables import Boolean


def fmi_variable(var, getter, setter):
    """The pythonfmu ScalarVariable for a fmi.variables.Variable with the given getter/setter."""
    kind = Boolean if var.kind == "Boolean" else Real
    return kind(var.name, causality=getattr(Fmi2Causality, var.causality),
                variability=getattr(Fmi2Variability, var.variability), description=var.description,
                getter=getter, setter=setter)


def state_bytes(state: bytes) -> bytes:
    """The slaves keep their FMU state as versioned bytes already: (de)serialising is the identity."""
    return bytes(state)
