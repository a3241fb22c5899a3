"""The paper's sliding force through the RailTrack FMU with fmpy, against railgreen's offline solution.

    python build_fmu.py --observers 0 --positions -4.188 --out dist/RailTrackObserver.fmu
    python examples/moving_force_fmpy.py --fmu dist/RailTrackObserver.fmu --out results

A 1 N force (constant, 148 Hz and 772 Hz) slides at 40 m/s from -6 d to +6 d. The FMU is driven
step by step (FMU2Slave: doStep, then the inputs of the new time, then the outputs); the offline
reference is eq. (6) with the force standing still for 0.2 s first (the FMU starts in static
equilibrium). Plots the observer at O and the contact, and prints the differences.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railgreen import paper_track
from railgreen.moving_load import moving_load_response, moving_receiver_response

SPEED = 40.0
PRE_S = 0.2


def run_fmu(fmu: str, force: np.ndarray, path: np.ndarray, dt: float) -> np.ndarray:
    """(w at the contact, w at observer 1) at every sample."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="rail")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["F[1]"], vr["x[1]"]], [force[0], path[0]])
    slave.exitInitializationMode()
    outputs = [vr["w[1]"], vr["w_obs[1]"]]
    record = [slave.getReal(outputs)]
    for k in range(1, force.size):
        slave.doStep(currentCommunicationPoint=(k - 1) * dt, communicationStepSize=dt)
        slave.setReal([vr["F[1]"], vr["x[1]"]], [force[k], path[k]])
        record.append(slave.getReal(outputs))
    slave.terminate()
    slave.freeInstance()
    return np.array(record)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", default="dist/RailTrackObserver.fmu", help="RailTrack FMU with one observer at O")
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args()
    md = read_model_description(args.fmu)
    dt = float(md.defaultExperiment.stepSize)
    track = paper_track()
    a, b = -6 * track.d, 6 * track.d
    t = dt * np.arange(int(round((b - a) / SPEED / dt)) + 1)
    path = a + SPEED * t
    pre = int(round(PRE_S / dt))
    rows = []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for row, freq in enumerate((None, 148.0, 772.0)):
        force = np.ones_like(t) if freq is None else np.sin(2 * np.pi * freq * t)
        w = run_fmu(args.fmu, force, path, dt)
        history = np.concatenate([np.full(pre, force[0]), force])
        positions = np.concatenate([np.full(pre, path[0]), path])
        observer = moving_load_response(track, [0.0], history, positions, dt, progress=True)[pre:, 0]
        samples = np.linspace(0, t.size - 1, 9).astype(int)
        contact = moving_receiver_response(track, positions, history, positions, dt, pre + samples)
        err_obs = np.max(np.abs(w[:, 1] - observer)) / np.max(np.abs(observer))
        err_contact = np.max(np.abs(w[samples, 0] - contact)) / np.max(np.abs(w[:, 0]))
        label = "constant" if freq is None else f"{freq:g} Hz"
        rows.append(f"| {label} | {err_obs * 100:.3f} % | {err_contact * 100:.3f} % |")
        for col, (series, ref, where) in enumerate(((w[:, 1], observer, "observer at O"), (w[:, 0], None, "contact"))):
            ax = axes[row, col]
            ax.plot(path, series * 1e9, label="FMU")
            if ref is not None:
                ax.plot(path, ref * 1e9, "--", label="offline eq. (6)")
            else:
                ax.plot(path[samples], contact * 1e9, "o", label="offline eq. (6)")
            ax.set(title=f"1 N {label} at 40 m/s, {where}", ylabel="w (nm)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("force position (m)")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "moving_force_fmu_vs_offline.png", dpi=110)
    print(f"dt = {dt} s; max difference FMU vs offline, in % of the peak:")
    print("| force | observer at O | contact |\n|---|---|---|\n" + "\n".join(rows))
    print(f"plot: {args.out / 'moving_force_fmu_vs_offline.png'}")


if __name__ == "__main__":
    main()
