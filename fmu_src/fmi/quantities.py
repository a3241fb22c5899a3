"""The outputs of the kernel quantities beyond w (sleeper and observer quantities) and their kernel files: shared by
the rail models' variable lists (the Wheel FMU, which carries no kernel, does not use them)."""

from __future__ import annotations

from typing import Callable

from ...kernel import KERNEL_QUANTITIES, SLEEPER_QUANTITIES
from .variables import Variable

#: resources/ of an FMU with sleeper or observer quantities: the kernel of each quantity (read by both runtimes)
QUANTITY_KERNEL_FILES = {quantity: f"kernel_{quantity}.bin" for quantity in KERNEL_QUANTITIES if quantity != "w"}
#: what an observer exactly at a sleeper reads of a quantity that jumps there (the kernel's table reads the moment
#: just inside a bay at its end nodes; a receiver at (k + 1/2) d falls in bay k + 1, to its right)
AT_A_SLEEPER = {"M": "; it jumps at a sleeper by the support's point moment (0.7 % of the static moment under a load "
                     "for the paper track): an observer exactly at a sleeper reads the limit from the right (larger x)"}


def quantity_variables(quantities: tuple[str, ...], receivers: tuple[float, ...], kind: str,
                       place: Callable[[str, int], tuple[str, int]], depends: tuple[str, ...] = (),
                       suffix: str = "", fixed: bool = True) -> list[Variable]:
    """The outputs quantity + suffix [k] of each quantity (railgreen.kernel.KERNEL_QUANTITIES) at each receiver (kind:
    "sleeper" or "observer"; positions m, named in the description where fixed); place(quantity, k) gives each its
    model attribute and index."""
    out = []
    for quantity in quantities:
        unit, meaning = KERNEL_QUANTITIES[quantity]
        for k, x in enumerate(receivers):
            attribute, index = place(quantity, k)
            where = f"{kind} {k + 1}" + (f" (x = {x:g} m)" if fixed else "")
            out.append(Variable(f"{quantity}{suffix}[{k + 1}]", "Real", "output", f"{meaning}, at {where}; the rail's "
                                f"kernel band limits it as it does w{AT_A_SLEEPER.get(quantity, '')}", unit=unit,
                                initial="calculated", attribute=attribute, index=index, depends=depends))
    return out


def sleeper_variables(sleepers: tuple[float, ...], place: Callable[[str, int], tuple[str, int]],
                      depends: tuple[str, ...] = ()) -> list[Variable]:
    """The outputs Q_pad[k], Q_ballast[k], z_sleeper[k] of the sleepers at these positions (m), per quantity of
    railgreen.kernel.SLEEPER_QUANTITIES (:func:`quantity_variables`)."""
    return quantity_variables(SLEEPER_QUANTITIES, sleepers, "sleeper", place, depends)
