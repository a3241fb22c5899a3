"""The record of one FMU variable, shared by every model's variable list (value reference = position)."""

from __future__ import annotations

from typing import Callable
from dataclasses import dataclass

from ...kernel import KERNEL_QUANTITIES, SLEEPER_QUANTITIES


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

#: resources/ of an FMU with sleeper outputs: the kernel of each sleeper quantity (read by both runtimes)
SLEEPER_KERNEL_FILES = {quantity: f"kernel_{quantity}.bin" for quantity in SLEEPER_QUANTITIES}


def sleeper_variables(sleepers: tuple[float, ...], place: Callable[[str, int], tuple[str, int]],
                      depends: tuple[str, ...] = ()) -> list[Variable]:
    """The outputs Q_pad[k], Q_ballast[k], z_sleeper[k] of the sleepers at these positions (m), per quantity of
    railgreen.kernel.SLEEPER_QUANTITIES; place(quantity, k) gives each its model attribute and index."""
    out = []
    for quantity in SLEEPER_QUANTITIES:
        unit, meaning = KERNEL_QUANTITIES[quantity]
        for k, x in enumerate(sleepers):
            attribute, index = place(quantity, k)
            out.append(Variable(f"{quantity}[{k + 1}]", "Real", "output", f"{meaning}, at sleeper {k + 1} (x = {x:g} "
                                f"m); the rail's kernel band limits it as it does w", unit=unit,
                                initial="calculated", attribute=attribute, index=index, depends=depends))
    return out
