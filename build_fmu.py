"""Build the RailTrack FMU (FMI 2.0 co-simulation) from a track file: kernel (cached) -> FMU -> validated.

    python build_fmu.py [--track FILE.toml] [--contacts N] [--observers X,...] [--out PATH.fmu]
                        [--dt S] [--memory S] [--range M] [--grid-step M] [--near-time S] [--cache-dir DIR]
                        [--runtime native|python] [--platforms linux64[,win64]] [--fmi 2|3]
                        [--system rail|one_wheel|bogie] [--model railtrack|wheel]
                        [--contact suspension|wheel|hertz] [--roughness FILE.csv]
                        [--system vehicle_suspension|vehicle_wheel|vehicle_hertz]

Defaults: the paper's track, one contact, no observer, dist/RailTrack.fmu, dt = 1/40000 s,
memory 0.1 s, influence range 6 m, the native runtime (the Python one where no C compiler exists) for
linux64 (--platforms linux64,win64 adds binaries/win64/<id>.dll, cross-compiled with mingw-w64).
--contact builds the RailContact FMU instead: the rail carrying the wheel contacts (and, by contract, the
unsprung masses and primary suspensions) for vehicle models that exchange kinematics and forces
(dist/RailContact.fmu; native or Python runtime, as RailTrack). The run prints what it built and the kernel's measured accuracy. A thin command line over
railgreen.build, whose functions take the same settings as keyword arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from railgreen import default_track_path
from railgreen.build import (RUNTIMES, SYSTEMS, build_contact_fmu, build_coupled_system, build_railtrack_fmu,
                             build_wheel_fmu, write_ssp)
from railgreen.contact import CONTRACTS
from railgreen.systems import VEHICLE_SYSTEMS, write_vehicle_ssp
from railgreen.fmus.models.Wheel.variables import WHEEL_PARAMETERS
from railgreen.kernel import KernelSettings
from railgreen.streaming import METHODS
from railgreen.wheel import WheelParameters

ROOT = Path(__file__).resolve().parent


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", type=Path, default=default_track_path(), help="track TOML (default: the paper's)")
    parser.add_argument("--contacts", type=int, default=1, help="number of wheel contacts N (default 1)")
    parser.add_argument("--observers", type=_floats, default=(), help="fixed observer positions, m, comma-separated")
    parser.add_argument("--positions", type=_floats, default=None, help="initial contact positions, m (default 0, -2.5, ...)")
    parser.add_argument("--out", type=Path, default=ROOT / "dist" / "RailTrack.fmu", help="FMU path")
    defaults = KernelSettings()
    parser.add_argument("--dt", type=float, default=defaults.dt, help="kernel time step, s")
    parser.add_argument("--memory", type=float, default=defaults.memory, help="kernel memory, s")
    parser.add_argument("--range", type=float, default=defaults.influence_range, help="influence range, m")
    parser.add_argument("--grid-step", type=float, default=defaults.grid_step, help="kernel grid step in a bay, m")
    parser.add_argument("--near-time", type=float, default=defaults.near_time,
                        help="fast method: the lags convolved from the table, s (the older ones from the poles); "
                             "shorter is cheaper and less accurate (0.8e-3: ~17 %% fewer instructions a step, "
                             "fast-vs-exact error up to 3.5e-4 of the peak instead of 2.6e-4)")
    parser.add_argument("--cache-dir", type=Path, default=ROOT / ".cache" / "kernels", help="kernel cache")
    parser.add_argument("--system", choices=sorted({*SYSTEMS, *VEHICLE_SYSTEMS}),
                        help="also pack an SSP system (--out then names the .ssp); vehicle_<contract>: a RailContact FMU "
                             "of that contract with the example vehicle of examples/vehicles")
    parser.add_argument("--model", choices=["railtrack", "wheel"], default="railtrack", help="which FMU to build")
    parser.add_argument("--wheelbase", type=float, default=2.5, help="bogie wheelbase, m (--system bogie)")
    parser.add_argument("--naive", action="store_true", help="coupled systems: naive explicit exchange of w")
    parser.add_argument("--runtime", choices=RUNTIMES, default=None,
                        help="RailTrack runtime: native (compiled C, no Python in the host; the default where a C "
                             "compiler exists) or python (pythonfmu)")
    parser.add_argument("--platforms", type=lambda text: tuple(p.strip() for p in text.split(",") if p.strip()),
                        default=None, help="native RailTrack runtime: binaries for these platforms, comma-separated "
                                           "(linux64, win64; default linux64)")
    parser.add_argument("--method", choices=METHODS, default="fast",
                        help="RailTrack convolution: fast (near lags + decaying pole states: the cost does not grow "
                             "with --memory) or exact (all lags of the table: the reference); default fast")
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                        help="FMI version of the RailTrack FMU (3: native runtime, arrays; default 2)")
    parser.add_argument("--contact", choices=CONTRACTS, default=None,
                        help="build the RailContact FMU of this contract: suspension (rail side carries wheels and "
                             "primary suspension), wheel (wheels and Hertz contact) or hertz (the contact alone)")
    parser.add_argument("--roughness", type=Path, default=None,
                        help="--contact: rail-fixed roughness table, CSV with header x,r (m; linear between points, "
                             "zero outside; r > 0 a bump toward the wheel)")
    for name, unit, default, text in WHEEL_PARAMETERS:
        parser.add_argument(f"--{name.replace('_', '-')}", type=float, default=default, help=f"wheel {text}, {unit}")
    args = parser.parse_args(argv)
    settings = KernelSettings(dt=args.dt, memory=args.memory, influence_range=args.range, grid_step=args.grid_step,
                              near_time=args.near_time)
    if args.platforms is not None and (args.model == "wheel" or args.system in ("one_wheel", "bogie")):
        parser.error("--platforms applies to the RailTrack FMU alone (--model railtrack, --system rail or none)")
    if args.system in VEHICLE_SYSTEMS:
        if args.contact not in (None, VEHICLE_SYSTEMS[args.system]):
            parser.error(f"--system {args.system} is a {VEHICLE_SYSTEMS[args.system]} system, not --contact {args.contact}")
        args.contact, args.contacts = VEHICLE_SYSTEMS[args.system], 2
    if args.roughness is not None and args.contact is None:
        parser.error("--roughness applies to the RailContact FMU (--contact suspension|wheel|hertz)")
    if args.contact is not None:
        try:
            return _contact(args, settings)
        except ValueError as err:  # bad settings or a bad roughness file: the reason, without a traceback
            parser.exit(2, f"{parser.prog}: error: {err}\n")
    if args.model == "wheel":
        out = args.out if args.out.name != "RailTrack.fmu" else args.out.with_name("Wheel.fmu")
        summary = build_wheel_fmu(out=out, step=args.dt)
        print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, model identifier {summary['model_identifier']})")
        print(f"  fmpy validate: {'no problems' if not summary['problems'] else summary['problems']}")
        return 1 if summary["problems"] else 0
    if args.system in ("one_wheel", "bogie"):
        wheel = WheelParameters(**{name: getattr(args, name) for name, *_ in WHEEL_PARAMETERS})
        summary = build_coupled_system(system=args.system, out=args.out, wheel=wheel, wheelbase=args.wheelbase,
                                       implicit=not args.naive, track_file=args.track, settings=settings,
                                       cache_dir=args.cache_dir, runtime=args.runtime)
        print(f"packed {summary['ssp']} (rail {summary['rail']['model_identifier']}, wheel "
              f"{summary['wheel']['model_identifier']}); fmpy validate: {summary['problems'] or 'no problems'}")
        return 1 if summary["problems"] else 0
    fmu_out = args.out.with_suffix(".fmu") if args.system else args.out
    summary = build_railtrack_fmu(track_file=args.track, contacts=args.contacts, observers=args.observers, out=fmu_out,
                                  settings=settings, cache_dir=args.cache_dir, initial_positions=args.positions,
                                  runtime=args.runtime, platforms=args.platforms or ("linux64",), fmi=args.fmi,
                                  method=args.method)
    if args.system:
        print(f"packed {write_ssp(system=args.system, out=args.out, fmus={'RailTrack.fmu': Path(summary['fmu'])})}")
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, {summary['runtime']} runtime for "
          f"{', '.join(summary['platforms'])}, model identifier {summary['model_identifier']})")
    print(f"  kernel {summary['kernel_file']}: {summary['kernel_bytes'] / 1e6:.2f} MB, measured interpolation error "
          f"{summary['kernel_accuracy']:.2e} of the kernel peak")
    print(f"  the kernel is tapered to zero over the last {settings.taper} m before +-{settings.influence_range} m; "
          f"where the taper begins it is still {summary['peak_at_range']:.1%} of its peak (use --range for widely "
          f"spaced contacts); {args.method} method")
    print(f"  {summary['seconds']:.1f} s in all; fmpy validate: {'no problems' if not summary['problems'] else ''}")
    for problem in summary["problems"]:
        print(f"  PROBLEM: {problem}")
    return 1 if summary["problems"] else 0


VEHICLES = {"suspension": "HalfBogieFrame", "wheel": "SprungHalfBogie", "hertz": "HalfBogieWithWheels"}


def _contact(args: argparse.Namespace, settings: KernelSettings) -> int:
    """The RailContact FMU; with a vehicle system, also the example vehicle and the SSP."""
    out = args.out if args.out.name != "RailTrack.fmu" else args.out.with_name("RailContact.fmu")
    if args.system:
        ssp = out if out.name != "RailContact.fmu" else out.with_name(f"{args.system}.ssp")
        out = ssp.with_name(ssp.stem + "_RailContact.fmu")
    summary = build_contact_fmu(contract=args.contact, track_file=args.track, contacts=args.contacts, out=out,
                                settings=settings, cache_dir=args.cache_dir, initial_positions=args.positions,
                                roughness=args.roughness, runtime=args.runtime, method=args.method,
                                platforms=args.platforms or ("linux64",))
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, contract {args.contact}, {summary['runtime']} "
          f"runtime, model identifier {summary['model_identifier']}) in {summary['seconds']:.1f} s")
    print(f"  fmpy validate: {'no problems' if not summary['problems'] else summary['problems']}")
    if args.system and not summary["problems"]:
        sys.path.insert(0, str(ROOT / "examples" / "vehicles"))
        from build_vehicles import build_vehicle_fmus  # the example vehicles: in a checkout of railgreen

        vehicle = build_vehicle_fmus(out.parent / f"{ssp.stem}_vehicles")[VEHICLES[args.contact]]
        ssp = write_vehicle_ssp(system=args.system, out=ssp, rail_fmu=out, vehicle_fmu=vehicle,
                                vehicle_parameters={"speed": args.speed})
        print(f"packed {ssp} (rail {summary['model_identifier']}, vehicle {vehicle.stem} at {args.speed:g} m/s)")
    return 1 if summary["problems"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
