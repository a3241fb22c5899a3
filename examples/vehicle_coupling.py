"""A vehicle model on the rail: the example half bogies (examples/vehicles) on RailContact FMUs, with fmpy and a
fixed-step master of its own, against the monolithic solution of the same equations; the accuracy table.

    python examples/vehicle_coupling.py --out results                        # the README's table (about 15 min)
    python examples/vehicle_coupling.py --duration 0.1 --speeds 40 --cases dip --out results   # a quick look
    python examples/vehicle_coupling.py --integrators --duration 0.03 --speeds 60 --steps 2.5e-5,1e-4 --out results
        # hertz across the vehicle's integrators (rk4, zoh, trapezoidal) and the FMU's trapezoidal_vehicle, over the
        # dip, against the monolithic and the finite-element solutions

Master algorithm (Jacobi, as libcosim and Ecos): at every communication point both FMUs get the other's outputs
of that point, then both step. The connections are the contract's (railgreen.contact.CONTRACT_CONNECTIONS):
suspension: vehicle za, vza, x, v -> rail, rail S_apply -> vehicle S; wheel: vehicle S, x, v -> rail, rail z, vz
-> vehicle; hertz: vehicle z, vz, x, v -> rail, rail F_apply -> vehicle F. The error is the largest contact-force
difference over the run, of the dynamic force amplitude (max |F - F0| of the monolithic solution).
"""

from __future__ import annotations

import argparse
import json
import runpy
import tempfile
import time
from pathlib import Path

import numpy as np

from railgreen import default_track_path
from railgreen.build import build_contact_fmu
from railgreen.contact import CONTRACT_CONNECTIONS, CONTRACTS, ContactParameters, Roughness
from railgreen.coupled import HalfBogie, simulate_vehicle_monolithic
from railgreen.fe_newmark import simulate_vehicle_fe
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel
from railgreen.track import TrackParameters
from railgreen.vehicles import CONTRACT_MODELS, build_vehicle_fmus

HERE = Path(__file__).resolve().parent
Instance = runpy.run_path(str(HERE / "coupled_fmpy.py"))["Instance"]  # the fmpy instance of the coupled example

STEPS = (2.5e-5, 1e-4, 1e-3)  # communication steps, s


def run_vehicle(rail_fmu: str, vehicle_fmu: str, contract: str, h: float, steps: int, contacts: int = 2,
                vehicle_start: dict | None = None, rail_start: dict | None = None) -> dict:
    """The co-simulation; per contact after every step k (lists): the rail's contact force F (N) and w (m);
    t: the master time after the step, (k + 1) h. The vehicle's start outputs reach the rail during its
    initialization (an fmpy script can pass them; libcosim and Ecos pass them before the first step);
    vehicle_start, rail_start: parameters of either FMU (e.g. integration, trapezoidal_vehicle)."""
    to_rail, to_vehicle = CONTRACT_CONNECTIONS[contract]
    vehicle = Instance(vehicle_fmu, "vehicle", vehicle_start)
    rail_in = [(f"{r}[{i}]", f"{v}[{i}]") for r, v in to_rail.items() for i in range(1, contacts + 1)]
    vehicle_in = [(f"{v}[{i}]", f"{r}[{i}]") for v, r in to_vehicle.items() for i in range(1, contacts + 1)]
    rail = Instance(rail_fmu, "rail", {**(rail_start or {}),
                                       **dict(zip([r for r, _ in rail_in], vehicle.get([v for _, v in rail_in])))})
    record = {"t": [], "F": [], "w": []}
    forces = [f"F[{i}]" for i in range(1, contacts + 1)]
    displacements = [f"w[{i}]" for i in range(1, contacts + 1)]
    for k in range(steps):
        to_the_rail = dict(zip([r for r, _ in rail_in], vehicle.get([v for _, v in rail_in])))
        to_the_vehicle = dict(zip([v for v, _ in vehicle_in], rail.get([r for _, r in vehicle_in])))
        rail.set(to_the_rail)
        vehicle.set(to_the_vehicle)
        rail.slave.doStep(k * h, h)
        vehicle.slave.doStep(k * h, h)
        record["t"].append((k + 1) * h)
        record["F"].append(rail.get(forces))
        record["w"].append(rail.get(displacements))
    rail.close()
    vehicle.close()
    return record


def roughness_cases(length: float, seed: int = 7) -> dict[str, np.ndarray]:
    """Rail-fixed roughness tables (x, r in m) over [-3 m, length]: a 0.6 mm deep cosine dip, 0.3 m long at
    x = 0.3 m; and broadband roughness: random phases, wavelengths 0.04-2 m, amplitude spectrum falling as the
    wavelength^1.5 (a rail-roughness shape), 15 um rms, sampled every 5 mm, faded in over x = 0..1 m (every
    wheel starts on smooth rail: a vehicle model's wheels start at rest, as the monolithic solution's do there)."""
    x_dip = np.linspace(0.3, 0.6, 61)
    dip = np.column_stack([x_dip, -3e-4 * (1 - np.cos(2 * np.pi * (x_dip - 0.3) / 0.3))])
    rng = np.random.default_rng(seed)
    wavelengths = np.geomspace(0.04, 2.0, 200)
    amplitudes = wavelengths**1.5
    phases = rng.uniform(0, 2 * np.pi, wavelengths.size)
    x = np.arange(-3.0, length, 0.005)
    r = np.sin(2 * np.pi * x[:, None] / wavelengths[None] + phases[None]) @ amplitudes
    r *= 15e-6 / np.sqrt(np.mean(r[x >= 1.0] ** 2))
    fade_in = np.where(x < 0, 0.0, np.where(x < 1.0, (1 - np.cos(np.pi * np.clip(x, 0, 1))) / 2, 1.0))
    return {"dip": dip, "broadband": np.column_stack([x, r * fade_in])}


def accuracy(*, duration: float, speeds: tuple[float, ...], cases: tuple[str, ...], steps: tuple[float, ...],
             folder: Path, settings: KernelSettings = KernelSettings(), track_file: Path = default_track_path()) -> list[dict]:
    """Error of every contract, communication step, case and speed (one row each)."""
    kernel = cached_kernel(TrackParameters.from_toml(track_file), settings, Path(".cache") / "kernels")[0]
    vehicles = build_vehicle_fmus(folder)
    tables = roughness_cases(max(speeds) * duration + 5.0)
    rows = []
    for case in cases:
        table = folder / f"{case}.csv"
        np.savetxt(table, tables[case], delimiter=",", header="x,r", comments="")
        rails = {c: build_contact_fmu(contract=c, contacts=2, out=folder / f"{case}_{c}.fmu", settings=settings,
                                      roughness=table, progress=False)["fmu"] for c in CONTRACTS}
        for speed in speeds:
            started = time.perf_counter()
            reference = simulate_vehicle_monolithic(kernel, HalfBogie(speed=speed), duration,
                                                    Roughness(*map(tuple, tables[case].T)))
            dynamic = float(np.max(np.abs(reference["F"] - ContactParameters().static_force)))
            print(f"{case}, {speed:g} m/s: monolithic solution in {time.perf_counter() - started:.0f} s, dynamic "
                  f"force {dynamic / 1e3:.1f} kN", flush=True)
            for contract in CONTRACTS:
                for h in steps:
                    samples = int(round(h / kernel.dt))
                    count = int(round(duration / h))
                    result = run_vehicle(rails[contract], str(vehicles[CONTRACT_MODELS[contract]]), contract, h, count,
                                         vehicle_start={"speed": speed})
                    force = np.array(result["F"])
                    error = float(np.max(np.abs(force - reference["F"][samples::samples][:count])) / dynamic)
                    rows.append({"contract": contract, "step": h, "case": case, "speed": speed, "error": error,
                                 "finite": bool(np.all(np.isfinite(force))), "dynamic_force": dynamic})
                    print(f"  {contract:10s} h = {h * 1e6:6.0f} us: {error:.2e}", flush=True)
    return rows


#: (the example vehicle's integration, the RailContact FMU's trapezoidal_vehicle) of the integrator table
INTEGRATOR_CASES = (("rk4", False), ("zoh", False), ("trapezoidal", True), ("trapezoidal", False))


def integrator_accuracy(*, duration: float, speeds: tuple[float, ...], steps: tuple[float, ...], folder: Path,
                        settings: KernelSettings = KernelSettings(),
                        track_file: Path = default_track_path()) -> list[dict]:
    """hertz over the dip: the error of every INTEGRATOR_CASES row, step and speed against the monolithic solution
    (the same kernel: the coupling error alone) and the finite-element one (railgreen.fe_newmark, for the record:
    its own mesh error is in it)."""
    track = TrackParameters.from_toml(track_file)
    kernel = cached_kernel(track, settings, Path(".cache") / "kernels")[0]
    vehicle = str(build_vehicle_fmus(folder)["HalfBogieWithWheels"])
    dip = roughness_cases(max(speeds) * duration + 5.0)["dip"]
    np.savetxt(folder / "dip.csv", dip, delimiter=",", header="x,r", comments="")
    rail = build_contact_fmu(contract="hertz", contacts=2, out=folder / "dip_hertz.fmu", settings=settings,
                             roughness=folder / "dip.csv", progress=False)["fmu"]
    roughness = Roughness(*map(tuple, dip.T))
    rows = []
    for speed in speeds:
        references = {"monolithic": simulate_vehicle_monolithic(kernel, HalfBogie(speed=speed), duration, roughness)["F"],
                      "fe": simulate_vehicle_fe(track, HalfBogie(speed=speed), duration, roughness, dt=kernel.dt)["F"]}
        dynamic = {name: float(np.max(np.abs(f - ContactParameters().static_force))) for name, f in references.items()}
        for integration, trapezoidal_vehicle in INTEGRATOR_CASES:
            for h in steps:
                samples, count = int(round(h / kernel.dt)), int(round(duration / h))
                force = np.array(run_vehicle(rail, vehicle, "hertz", h, count,
                                             vehicle_start={"speed": speed, "integration": integration},
                                             rail_start={"trapezoidal_vehicle": trapezoidal_vehicle})["F"])
                errors = {name: float(np.max(np.abs(force - f[samples::samples][:count])) / dynamic[name])
                          for name, f in references.items()}
                rows.append({"integration": integration, "trapezoidal_vehicle": trapezoidal_vehicle, "step": h,
                             "speed": speed, **errors})
                print(f"  {integration:11s} trapezoidal_vehicle = {trapezoidal_vehicle!s:5s} h = {h * 1e6:4.0f} us: "
                      f"{errors['monolithic']:.2e} (monolithic), {errors['fe']:.2e} (FE)", flush=True)
    return rows


def integrator_table(rows: list[dict]) -> str:
    """Markdown: per integrator case and step, the worst error over the speeds against both references."""
    steps = sorted({r["step"] for r in rows})
    lines = ["| vehicle integration | `trapezoidal_vehicle` | " + " | ".join(
        f"{h * 1e6:g} us: monolithic | {h * 1e6:g} us: FE" for h in steps) + " |", "|---" * (2 + 2 * len(steps)) + "|"]
    for integration, trapezoidal_vehicle in INTEGRATOR_CASES:
        cells = [f"{100 * max(r[ref] for r in rows if (r['integration'], r['trapezoidal_vehicle'], r['step']) == (integration, trapezoidal_vehicle, h)):.3f} %"
                 for h in steps for ref in ("monolithic", "fe")]
        lines.append(f"| {integration} | {str(trapezoidal_vehicle).lower()} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    """Markdown: per contract and step, the worst error over the cases and speeds."""
    steps = sorted({r["step"] for r in rows})
    lines = ["| contract | " + " | ".join(f"{h * 1e6:g} us" for h in steps) + " |",
             "|---" * (len(steps) + 1) + "|"]
    for contract in CONTRACTS:
        worst = [max(r["error"] for r in rows if r["contract"] == contract and r["step"] == h) for h in steps]
        lines.append(f"| `{contract}` | " + " | ".join(f"{e:.1e}" for e in worst) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    parser.add_argument("--speeds", type=lambda t: tuple(map(float, t.split(","))), default=(40.0, 60.0), help="m/s")
    parser.add_argument("--cases", type=lambda t: tuple(t.split(",")), default=("dip", "broadband"))
    parser.add_argument("--steps", type=lambda t: tuple(map(float, t.split(","))), default=STEPS, help="s")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--integrators", action="store_true",
                        help="hertz over the dip across the vehicle's integrators instead of the contracts' table")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="railgreen_vehicles_") as tmp:
        if args.integrators:
            rows = integrator_accuracy(duration=args.duration, speeds=args.speeds, steps=args.steps, folder=Path(tmp))
        else:
            rows = accuracy(duration=args.duration, speeds=args.speeds, cases=args.cases, steps=args.steps,
                            folder=Path(tmp))
    args.out.mkdir(parents=True, exist_ok=True)
    name = "vehicle_integrators.json" if args.integrators else "vehicle_accuracy.json"
    (args.out / name).write_text(json.dumps(rows, indent=1))
    print(integrator_table(rows) if args.integrators else table(rows))
    print(f"wrote {args.out / name}")


if __name__ == "__main__":
    main()
