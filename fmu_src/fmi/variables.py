"""The record of one FMU variable, shared by every model's variable list (value reference = position)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 scalar variable (Real or Boolean)."""

    name: str
    kind: str  # "Real" or "Boolean"
    causality: str  # parameter, input, output
    description: str
    unit: str | None = None
    start: float | bool | None = None
    variability: str = "continuous"
    initial: str | None = None
    attribute: str = ""  # model attribute that holds the value
    index: int = 0  # element of that attribute (list) or -1 for a scalar
    depends: tuple[str, ...] = ()  # for outputs: the input attributes it depends on directly
    limit: float | None = None  # Reals: values beyond +-limit are refused (min/max in the model description)
    minimum: float | None = None  # Reals with a limit: the declared min where it is not -limit (the model checks it)
