"""Wheels and rail solved together (monolithic): the reference that co-simulations are checked against."""

from __future__ import annotations

import numpy as np

from .kernel import GreenKernel
from .streaming import RailStream
from .wheel import WheelParameters, implicit_step, static_state


def simulate_monolithic(kernel: GreenKernel, wheels: list[WheelParameters], duration: float,
                        cross_coupling: bool = True, times: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Wheels and rail solved together, one kernel dt at a time; starts in static equilibrium.

    times (s): the time of each step as a co-simulation master hands it to the wheels (they place
    themselves at x0 + v t): default k dt; give a master's own time points to compare like with like
    (Ecos sums its steps, libcosim counts integer nanoseconds: their t differ from k dt in the last bits).
    Returns times (s), and per wheel the contact force F (N), rail displacement w (m) and z (m).
    """
    dt, n = kernel.dt, int(round(duration / kernel.dt))
    times = dt * np.arange(n) if times is None else np.asarray(times, dtype=float)[:n]
    if times.size < n:
        raise ValueError(f"{times.size} time points for {n} steps")
    positions0 = np.array([wh.position(-dt) for wh in wheels])  # the sample before t = 0
    loads = np.array([wh.static_load for wh in wheels])
    speeds = np.array([wh.speed for wh in wheels])
    stream = RailStream(kernel, len(wheels), cross_coupling=cross_coupling)
    stream.start(loads, positions0, speeds=speeds)  # steady moving loads up to t = 0
    c0, c1 = stream.compliances(0, speeds)
    w_start = stream.predicted(0, speeds) + (c0 + c1) * loads  # the rail under the steady moving loads
    states = [static_state(wh, w_start[i], positions0[i]) for i, wh in enumerate(wheels)]
    out = {"t": times, "F": np.zeros((n, len(wheels))), "w": np.zeros((n, len(wheels))),
           "z": np.zeros((n, len(wheels)))}
    for k in range(n):
        predicted, (c0, c1) = stream.predicted(0, speeds), stream.compliances(0, speeds)
        forces, positions = np.zeros(len(wheels)), np.zeros(len(wheels))
        for i, wh in enumerate(wheels):
            positions[i] = wh.position(times[k])
            w_known = predicted[i] + c1[i] * states[i].force
            states[i] = implicit_step(wh, states[i], dt, w_known, c0[i], wh.roughness(positions[i]))
            forces[i] = states[i].force
            out["w"][k, i] = w_known + c0[i] * forces[i]
            out["z"][k, i] = states[i].z
        out["F"][k] = forces
        stream.advance(1)
        stream.set_inputs(forces, positions)
    return out
