"""railgreen: the command line over the library, sub-commands mirroring it (as FMPy's command line mirrors its API).

    railgreen build railtrack|contact|wheel [options]   an FMU: track file -> kernel (cached) -> FMU, validated
    railgreen build system NAME [options]                an SSP system of FMUs (one_wheel, bogie, vehicle_<contract>)
    railgreen reproduce [--track FILE] [--out DIR]       the paper's figures and numbers (railgreen.paper)
    railgreen info FMU                                   a railgreen FMU's variables, kernel, band, accuracy, forces
    railgreen validate FMU                               fmpy's checks and a short run with the default experiment
    railgreen excitation spectrum|dip|weld|flat|track-psd   a roughness or defect profile CSV for --roughness

Each option's help states its unit and default (``--help``). A bad option, file or value is one line on stderr
and exit status 2; a built or validated FMU with problems gives exit status 1.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NoReturn

from . import __version__
from .build import (DEFAULT_CACHE, RUNTIMES, build_contact_fmu, build_coupled_system, build_railtrack_fmu,
                    build_wheel_fmu, write_ssp)
from .contact import CONTRACT_INPUTS, CONTRACTS, ContactParameters, read_wheel_roughness
from .excitation import (DEFAULT_STEP, NAMED_SPECTRA, TRACK_PSD_A_V, analysed_levels, dip_angle, dipped_joint,
                         named_spectrum, plot_profile, read_band_spectrum, roughness_from_spectrum, track_irregularity,
                         weld, wheel_flat, write_profile)
from .fmus.fmi.native import PLATFORMS
from .fmus.models.RailContact.variables import WHEEL_ROUGHNESS_FILE
from .fmus.models.Wheel.variables import WHEEL_PARAMETERS
from .kernel import KernelSettings, read_metadata
from .streaming import METHODS
from .systems import VEHICLE_SYSTEMS, write_vehicle_ssp
from .track import Defect, TrackParameters, default_track_path, read_defects
from .vehicles import CONTRACT_MODELS
from .vehicles.half_bogie import Parameters as VehicleParameters
from .wheel import WheelParameters

DIST = Path("dist")  # where built products go by default, below the working folder
#: the systems of a RailTrack FMU and Wheel FMUs
COUPLED_SYSTEMS = {"one_wheel": "a RailTrack FMU and one Wheel FMU",
                   "bogie": "a RailTrack FMU and two Wheel FMUs, --wheelbase apart"}
KERNEL_FILE = "resources/kernel.bin"
WHEEL_ROUGHNESS_RESOURCE = f"resources/{WHEEL_ROUGHNESS_FILE}"
MODELS = ("RailTrack", "RailContact", "Wheel")  # the models railgreen builds
#: the example vehicle (railgreen.vehicles) of each contract's system
CONTRACT_NOTES = {
    "suspension": "the FMU carries the wheels (mass m) and the primary suspensions: at rest S = S0, F = F0, z = 0",
    "wheel": "the FMU carries the wheels (mass m); the vehicle's suspension force S starts at S0: at rest F = F0, z = 0",
    "hertz": "the vehicle carries the wheels (m: their mass in the FMU's interface model): at rest F = F0",
}


class Parser(argparse.ArgumentParser):
    """argparse's parser with errors of one line on stderr (exit status 2), naming --help instead of the usage."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def one_line(message: object) -> str:
    return "; ".join(part.strip() for part in str(message).splitlines() if part.strip())


def numbers(text: str) -> tuple[float, ...]:
    """Comma-separated numbers: "0,-2.5" -> (0.0, -2.5)."""
    try:
        return tuple(float(value) for value in text.split(",") if value.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def names(text: str) -> tuple[str, ...]:
    """Comma-separated names: "linux64,win64" -> ("linux64", "win64")."""
    return tuple(name.strip() for name in text.split(",") if name.strip())


# ---- option groups (the build sub-commands and build_fmu.py compose them) ----------------------------------
def add_kernel_options(parser: argparse.ArgumentParser, cache_dir: Path = DEFAULT_CACHE) -> None:
    """The track file, the kernel's tabulation (defaults: KernelSettings()), its cache and the convolution method."""
    defaults = KernelSettings()
    group = parser.add_argument_group("kernel", "the track's Green's-function kernel (built once, then cached)")
    group.add_argument("--track", type=Path, default=default_track_path(), metavar="FILE.toml",
                       help="track description (default: the paper's track, %(default)s)")
    group.add_argument("--dt", type=float, default=defaults.dt, metavar="S",
                       help="kernel time step, s: communication steps are whole multiples of it (default %(default)s)")
    group.add_argument("--memory", type=float, default=defaults.memory, metavar="S",
                       help="kernel memory, s: the tabulated lags (default %(default)s)")
    group.add_argument("--range", dest="influence_range", type=float, default=defaults.influence_range, metavar="M",
                       help="influence range, m: loads farther apart do not see each other (default %(default)s)")
    group.add_argument("--grid-step", type=float, default=defaults.grid_step, metavar="M",
                       help="kernel grid step within a sleeper bay, m (default %(default)s)")
    group.add_argument("--near-time", type=float, default=defaults.near_time, metavar="S",
                       help="fast method: the lags convolved from the table, s (the older ones from the poles); "
                            "shorter is cheaper and less accurate (default %(default)s)")
    group.add_argument("--f-max", type=float, default=defaults.f_max, metavar="HZ",
                       help="the kernel's band, at most 0.9 of 1/(2 dt); wider is more accurate for stiff contacts "
                            "and costs a little more a step (docs/kernel.md, the band): frequencies 0 .. f_max, Hz "
                            "(default %(default)s)")
    group.add_argument("--cache-dir", type=Path, default=cache_dir, metavar="DIR",
                       help="kernel cache folder (default %(default)s)")
    group.add_argument("--method", choices=METHODS, default="fast",
                       help="convolution: fast (near lags + decaying pole states: the cost does not grow with "
                            "--memory) or exact (all lags of the table: the reference) (default %(default)s)")


def defect_line(defect: Defect) -> str:
    """What a defect does, in words and SI units."""
    parts = [f"pad x {defect.pad_factor:g}"] if defect.pad_factor != 1 else []
    parts += [f"ballast x {defect.ballast_factor:g}"] if defect.ballast_factor != 1 else []
    parts += [f"hanging {defect.gap * 1e3:g} mm above the ballast" if defect.gap else "ballast that cannot pull"
              ] if defect.gap is not None else []
    return ", ".join(parts) or "as intact"


def kernel_settings(args: argparse.Namespace) -> KernelSettings:
    """The KernelSettings of the kernel options (ValueError names a bad one)."""
    return KernelSettings(dt=args.dt, memory=args.memory, influence_range=args.influence_range,
                          grid_step=args.grid_step, near_time=args.near_time, f_max=args.f_max)


def add_contact_options(parser: argparse.ArgumentParser, observers: bool = False) -> None:
    """How many contacts, where they start (and, for RailTrack, the fixed observers)."""
    group = parser.add_argument_group("contacts")
    group.add_argument("--contacts", type=int, default=1, metavar="N",
                       help="number of wheel contacts N (default %(default)s)")
    group.add_argument("--positions", type=numbers, default=None, metavar="X,...",
                       help="contact positions at t = 0, m, comma-separated, one per contact "
                            "(default 0, -2.5, -5, ...: 2.5 m apart)")
    if observers:
        group.add_argument("--observers", type=numbers, default=(), metavar="X,...",
                           help="fixed observer positions, m, comma-separated (default: none)")
        group.add_argument("--observer-quantities", type=names,
                           default=(), metavar="Q,...",
                           help="what the observers read besides w, comma-separated, of v (v_obs, m/s), a (a_obs, "
                                "m/s2), M (M_obs, N m, sagging positive): each is a kernel of its own (about 45 s to "
                                "build once, 5 MB in the FMU at the default settings) and a stream every step "
                                "advances (its outputs are evaluated only when read) (default: none)")
    group.add_argument("--sleepers", type=numbers, default=(), metavar="X,...",
                       help="sleepers whose rail-seat force Q_pad, ballast force Q_ballast and displacement "
                            "z_sleeper are outputs: their positions (k + 1/2) d, m, comma-separated (any other "
                            "position is refused; each quantity is a kernel of its own, built once, and a stream a "
                            "step) (default: none)")


def add_runtime_options(parser: argparse.ArgumentParser, platforms: bool = True) -> None:
    """The FMU's runtime (and the platforms of the native one)."""
    group = parser.add_argument_group("runtime")
    group.add_argument("--runtime", choices=RUNTIMES, default=None,
                       help="native (compiled C, no Python in the host) or python (pythonfmu, numpy) "
                            "(default: native where a C compiler, cc, exists, else python)")
    if platforms:
        group.add_argument("--platforms", type=names, default=None, metavar="P,...",
                           help=f"native runtime: binaries for these platforms, comma-separated, of "
                                f"{', '.join(PLATFORMS)} (win64: cross-compiled with mingw-w64) (default linux64)")


def add_roughness_option(parser: argparse.ArgumentParser) -> None:
    """The rail-fixed roughness table and the wheel-fixed profile."""
    parser.add_argument("--roughness", type=Path, default=None, metavar="FILE.csv",
                        help="rail-fixed roughness table, CSV with header x,r (m; linear between points, zero "
                             "outside; r > 0 a bump toward the wheel) (default: none)")
    parser.add_argument("--wheel-roughness", type=Path, default=None, metavar="FILE.csv",
                        help="wheel-fixed profile (a wheel flat, an out-of-round wheel), CSV with header s,r (m; s the "
                             "rolled distance, from 0 to the wheel circumference, the last r equal to the first; "
                             "linear between points; r > 0 a bump toward the rail), evaluated at every kernel time "
                             "step; the FMU's wheel_profile[i] (default: contact 1 only) and wheel_phase[i] say which "
                             "wheels carry it where (default: none)")


def add_wheel_options(parser: argparse.ArgumentParser) -> None:
    """The wheel's parameters (WHEEL_PARAMETERS, defaults from WheelParameters)."""
    group = parser.add_argument_group("wheel", "the wheel's parameters (the Wheel FMU's start values)")
    for name, unit, default, text in WHEEL_PARAMETERS:
        group.add_argument(f"--{name.replace('_', '-')}", type=float, default=default,
                           help=f"wheel {text}, {unit} (default %(default)s)")


def add_coupling_options(parser: argparse.ArgumentParser) -> None:
    """How the wheels couple to the rail and, for a bogie, how far apart they are."""
    group = parser.add_argument_group("coupling")
    group.add_argument("--wheelbase", type=float, default=2.5, metavar="M",
                       help="bogie wheelbase, m (bogie only) (default %(default)s)")
    group.add_argument("--naive", action="store_true",
                       help="naive explicit exchange of w instead of the implicit contact (default: implicit)")


def add_fmi_option(parser: argparse.ArgumentParser) -> None:
    """The FMI version of a native FMU."""
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                        help="FMI version (3: native runtime, arrays) (default %(default)s)")


def add_out_option(parser: argparse.ArgumentParser, default: Path, what: str) -> None:
    parser.add_argument("--out", type=Path, default=default, metavar=f"PATH{default.suffix}",
                        help=f"{what} (default %(default)s)")


# ---- build: what each product does with its options ----------------------------------------------------------
def build_railtrack(args: argparse.Namespace) -> int:
    """The RailTrack FMU; with --system rail also the SSP (--out then names both: PATH.fmu, PATH.ssp)."""
    settings = kernel_settings(args)
    fmu = args.out.with_suffix(".fmu") if args.system else args.out
    summary = build_railtrack_fmu(track_file=args.track, contacts=args.contacts, observers=args.observers, out=fmu,
                                  settings=settings, cache_dir=args.cache_dir, initial_positions=args.positions,
                                  runtime=args.runtime, platforms=args.platforms or ("linux64",), fmi=args.fmi,
                                  method=args.method, sleepers=args.sleepers,
                                  observer_quantities=args.observer_quantities)
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, RailTrack, FMI {summary['fmi']}.0, "
          f"{summary['runtime']} runtime for {', '.join(summary['platforms'])}, {args.method} method, model "
          f"identifier {summary['model_identifier']}) in {summary['seconds']:.1f} s")
    print_kernel(summary["kernel_file"])
    if args.system:
        print(f"packed {write_ssp(system=args.system, out=args.out.with_suffix('.ssp'), fmus={'RailTrack.fmu': fmu})}")
    return verdict(summary["problems"])


def build_contact(args: argparse.Namespace) -> int:
    """The RailContact FMU of a contract."""
    return verdict(contact_fmu(args, contract=args.contract, contacts=args.contacts, out=args.out,
                               positions=args.positions, fmi=args.fmi)["problems"])


def contact_fmu(args: argparse.Namespace, *, contract: str, contacts: int, out: Path,
                positions: tuple[float, ...] | None, fmi: int = 2) -> dict:
    """Build a RailContact FMU (FMI version fmi) from the options and print what it is: kernel, band, accuracy,
    static forces."""
    summary = build_contact_fmu(contract=contract, track_file=args.track, contacts=contacts, out=out,
                                settings=kernel_settings(args), cache_dir=args.cache_dir, initial_positions=positions,
                                roughness=args.roughness, runtime=args.runtime, method=args.method,
                                platforms=args.platforms or ("linux64",), wheel_roughness=args.wheel_roughness,
                                sleepers=args.sleepers, fmi=fmi)
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, RailContact, contract {contract}, FMI "
          f"{summary['fmi']}.0, {summary['runtime']} runtime for {', '.join(summary['platforms'])}, {args.method} method, model identifier {summary['model_identifier']}) "
          f"in {summary['seconds']:.1f} s")
    print_kernel(summary["kernel_file"])
    if summary["wheel_profile"]:
        print(f"  {wheel_profile_line(**summary['wheel_profile'])}")
    for defect in read_defects(args.track, TrackParameters.from_toml(args.track).d):
        print(f"  defective sleeper at {defect.sleeper:g} m (from {args.track}): {defect_line(defect)}")
    for line in static_force_lines(contract, parameter_starts(read_fmu(out).model_description)):
        print(line)
    return summary


def build_wheel(args: argparse.Namespace) -> int:
    """The reference Wheel FMU (Python runtime)."""
    summary = build_wheel_fmu(out=args.out, step=args.dt, wheel=wheel_parameters(args))
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, Wheel, python runtime, model identifier "
          f"{summary['model_identifier']}, communication step {args.dt:g} s)")
    return verdict(summary["problems"])


def wheel_parameters(args: argparse.Namespace) -> WheelParameters:
    """The WheelParameters of the wheel options (ValueError names a bad one)."""
    return WheelParameters(**{name: getattr(args, name) for name, *_ in WHEEL_PARAMETERS})


def build_coupled(args: argparse.Namespace) -> int:
    """RailTrack and Wheel FMUs and the one_wheel or bogie SSP."""
    summary = build_coupled_system(system=args.name, out=args.out, wheel=wheel_parameters(args),
                                   wheelbase=args.wheelbase, implicit=not args.naive, track_file=args.track,
                                   settings=kernel_settings(args), cache_dir=args.cache_dir, runtime=args.runtime)
    print(f"packed {summary['ssp']} ({args.name}: rail {summary['rail']['model_identifier']}, wheel "
          f"{summary['wheel']['model_identifier']}, {'naive' if args.naive else 'implicit'} contact)")
    print_kernel(summary["rail"]["kernel_file"])
    return verdict(summary["problems"])


def build_vehicle_system(args: argparse.Namespace) -> int:
    """A RailContact FMU of the system's contract (2 contacts), the example vehicle FMU and the SSP."""
    from .vehicles import build_vehicle_fmus

    contract, ssp = VEHICLE_SYSTEMS[args.name], args.out
    rail = ssp.with_name(f"{ssp.stem}_RailContact.fmu")
    summary = contact_fmu(args, contract=contract, contacts=2, out=rail, positions=None)
    if summary["problems"]:
        return verdict(summary["problems"])
    print(f"building the example vehicles (railgreen.vehicles, pythonfmu) into {ssp.parent / f'{ssp.stem}_vehicles'}")
    vehicle = build_vehicle_fmus(ssp.parent / f"{ssp.stem}_vehicles")[CONTRACT_MODELS[contract]]
    write_vehicle_ssp(system=args.name, out=ssp, rail_fmu=rail, vehicle_fmu=vehicle,
                      vehicle_parameters={"speed": args.speed})
    print(f"packed {ssp} (rail {summary['model_identifier']}, vehicle {vehicle.stem} at {args.speed:g} m/s)")
    return verdict([])


def print_kernel(kernel_file: str | Path) -> None:
    print(f"  kernel {kernel_file}")
    for line in kernel_lines(read_metadata(Path(kernel_file).read_bytes(), str(kernel_file))):
        print(f"  {line}")


def kernel_lines(metadata: dict) -> list[str]:
    """A kernel's settings, band and measured accuracy (from its metadata), in a few lines."""
    s, accuracy, far = metadata["settings"], metadata["accuracy"], metadata["far_field"]
    return [f"band 0-{s['f_max']:g} Hz (df {s['df']:g} Hz); dt {s['dt']:g} s, memory {s['memory']:g} s, influence range "
            f"{s['influence_range']:g} m (tapered over its last {s['taper']:g} m), grid step {s['grid_step']:g} m, "
            f"near time {s['near_time']:g} s, {metadata['stored_bytes'] / 1e6:.2f} MB",
            f"measured accuracy: interpolation error {accuracy['max_error_over_peak']:.2e} of the kernel peak (static "
            f"{accuracy['static_error_over_static_peak']:.1e}), far-field fit {far['max_error_over_peak']:.2e} of the "
            f"peak ({far['poles']} poles)",
            f"where the range taper begins the kernel is still {metadata['peak_at_range_over_peak']:.1%} of its peak "
            f"(use --range for widely spaced contacts)"]


def static_force_lines(contract: str, starts: dict[str, float]) -> list[str]:
    """The static suspension force S0 and contact force F0 = S0 + m g of a RailContact FMU's parameter values."""
    p = ContactParameters(**{f.name: starts[f.name] for f in fields(ContactParameters) if f.name in starts})
    return [f"  static suspension force S0 = {p.static_load:g} N (static_load); static contact force F0 = S0 + m g = "
            f"{p.static_force:g} N (m = {p.mass:g} kg, g = {p.gravity:g} m/s2)",
            f"  {CONTRACT_NOTES[contract]}"]


def wheel_profile_line(points: int, circumference: float) -> str:
    return (f"wheel profile: {points} points, circumference {circumference:g} m (parameters wheel_profile[i]: which "
            f"wheels carry it, default contact 1; wheel_phase[i]: where, m)")


def verdict(problems: list[str]) -> int:
    """Print fmpy's verdict; the exit status (1 if any problem)."""
    print(f"  fmpy validate: {'no problems' if not problems else f'{len(problems)} problem(s)'}")
    for problem in problems:
        print(f"  PROBLEM: {problem}")
    return 1 if problems else 0


# ---- info and validate ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FmuFile:
    """An FMU archive: its path, file names and fmpy's reading of its model description."""

    path: Path
    names: tuple[str, ...]
    model_description: object  # fmpy.model_description.ModelDescription

    @property
    def has_sources(self) -> bool:
        return any(name.startswith("sources/") for name in self.names)

    @property
    def platforms(self) -> list[str]:
        return sorted({name.split("/")[1] for name in self.names if name.startswith("binaries/") and name.count("/") > 1})


def read_fmu(path: Path) -> FmuFile:
    """Open an FMU; ValueError (one line) if it is not a zip archive with a readable modelDescription.xml."""
    from fmpy import read_model_description

    try:
        with zipfile.ZipFile(path) as archive:
            names = tuple(archive.namelist())
    except zipfile.BadZipFile:
        raise ValueError(f"{path}: not an FMU (not a zip archive)") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot be read ({err.strerror})") from None
    if "modelDescription.xml" not in names:
        raise ValueError(f"{path}: not an FMU (no modelDescription.xml)")
    try:
        description = read_model_description(str(path), validate=False)  # fmpy's checks are validate's
    except Exception as err:  # fmpy raises what its XML parser and schema checks raise: the reason, in one line
        raise ValueError(f"{path}: unreadable modelDescription.xml ({one_line(err)})") from None
    return FmuFile(Path(path), names, description)


def read_wheel_roughness_of(fmu: FmuFile) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(s, r) of the wheel profile a RailContact FMU ships (resources/wheel_roughness.csv)."""
    with tempfile.TemporaryDirectory(prefix="railgreen_info_") as folder:
        with zipfile.ZipFile(fmu.path) as archive:
            path = Path(archive.extract(WHEEL_ROUGHNESS_RESOURCE, folder))
        return read_wheel_roughness(path)


def parameter_starts(model_description) -> dict[str, float]:
    """The start values of an FMU's scalar Real parameters, by name (not FMI 3.0 arrays such as wheel_phase)."""
    return {v.name: float(v.start) for v in model_description.modelVariables
            if v.causality == "parameter" and v.type in ("Real", "Float64") and v.start is not None
            and not getattr(v, "dimensions", None)}


def contract_of(model_description) -> str:
    """A RailContact FMU's contract, from its inputs (railgreen.contact.CONTRACT_INPUTS)."""
    inputs = {v.name.split("[")[0] for v in model_description.modelVariables if v.causality == "input"}
    for contract in CONTRACTS:
        if inputs == set(CONTRACT_INPUTS[contract]):
            return contract
    raise ValueError(f"inputs {sorted(inputs)} are of no RailContact contract ({', '.join(CONTRACTS)})")


def info(args: argparse.Namespace) -> int:
    """Print what a railgreen FMU is: model, runtime, platforms, kernel, band, accuracy, contract, variables."""
    fmu = read_fmu(args.fmu)
    md = fmu.model_description
    tool = md.generationTool or "unknown"
    if not tool.startswith("railgreen") or md.modelName not in MODELS or md.coSimulation is None:
        raise ValueError(f"{fmu.path}: an FMU, but not a railgreen one ({md.modelName!r}, generated by {tool})")
    runtime = "native" if "native" in tool else "python"
    sources = " (C sources included)" if fmu.has_sources else ""
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    print(f"{fmu.path}: {md.modelName}, FMI {md.fmiVersion} co-simulation, model identifier "
          f"{md.coSimulation.modelIdentifier}")
    print(f"  {runtime} runtime for {', '.join(fmu.platforms)}{sources}; generated by {tool}; default step {step} s")
    print(f"  {md.description}")
    if KERNEL_FILE in fmu.names:
        with zipfile.ZipFile(fmu.path) as archive:
            metadata = read_metadata(archive.read(KERNEL_FILE), f"{fmu.path}:{KERNEL_FILE}")
        print(f"kernel ({KERNEL_FILE}, track {metadata['track_hash'][:12]}):")
        for line in kernel_lines(metadata):
            print(f"  {line}")
    if md.modelName == "RailContact":
        contract = contract_of(md)
        print(f"contract {contract}:")
        for line in static_force_lines(contract, parameter_starts(md)):
            print(line)
        if WHEEL_ROUGHNESS_RESOURCE in fmu.names:
            s, _ = read_wheel_roughness_of(fmu)
            print(f"  {wheel_profile_line(len(s), s[-1])}")
    print_variables(md.modelVariables)
    return 0


def print_variables(variables: Sequence) -> None:
    """One line per variable: name (an FMI 3.0 array with its size, F[n_contacts]), causality, type, unit, start,
    description."""
    rows = [(v.name + "".join(f"[{d.variable.name if d.variable else d.start}]" for d in v.dimensions), v.causality, v.type, v.unit or "-", "" if v.start is None else str(v.start), v.description or "")
            for v in variables]
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    print(f"variables ({len(rows)}): name, causality, type, unit, start, description")
    for row in rows:
        print("  " + "  ".join(cell.ljust(width) for cell, width in zip(row, widths)) + "  " + row[5])


def validate(args: argparse.Namespace) -> int:
    """fmpy's validate_fmu, then a short run of the default experiment; exit status 1 if any problem."""
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    fmu = read_fmu(args.fmu)
    problems = list(validate_fmu(str(fmu.path)))
    print(f"{fmu.path}: fmpy validate_fmu: {len(problems)} problem(s)")
    if not problems:
        experiment = fmu.model_description.defaultExperiment
        step = float(experiment.stepSize) if experiment and experiment.stepSize else 1e-3
        start = float(experiment.startTime) if experiment and experiment.startTime else 0.0
        try:
            result = simulate_fmu(str(fmu.path), start_time=start, stop_time=start + args.steps * step,
                                  step_size=step, output_interval=step, validate=False)
            print(f"  simulate_fmu: {len(result) - 1} steps of {step:g} s from t = {start:g} s")
        except Exception as err:  # whatever the FMU or fmpy raise is the finding: reported, not a traceback
            problems.append(f"simulate_fmu of {args.steps} steps of {step:g} s failed: {one_line(err)}")
    for problem in problems:
        print(f"  PROBLEM: {problem}")
    return 1 if problems else 0


def reproduce(args: argparse.Namespace) -> int:
    from .paper import reproduce as reproduce_paper

    reproduce_paper(track_file=args.track, out=args.out, plots=not args.no_plots)
    return 0


def study(args: argparse.Namespace) -> int:
    missing = [name for name in ("dask.distributed", "pandas", "pyarrow", "xarray") if importlib.util.find_spec(
        name.split(".")[0]) is None]
    if missing:
        raise ValueError(f"railgreen study needs {', '.join(missing)}: pip install 'railgreen[study]'")
    from .study import load_study
    from .study_runner import run_study, study_counts_line

    plan = load_study(args.study)
    runs = plan.runs()
    print(f"{plan.name}: {len(runs)} runs, contract {plan.contract}, {plan.contacts()} contacts, step "
          f"{plan.run['step']:g} s, duration {plan.run['duration']:g} s; results in {args.out}")
    if args.dry_run:
        return 0
    try:
        counts = run_study(plan, args.out, workers=args.workers, scheduler=args.scheduler,
                           retry_failed=args.retry_failed, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"interrupted: the finished runs are in {args.out / 'runs'}; run the same command again to resume",
              file=sys.stderr)
        return 130
    print(study_counts_line(counts))
    if not args.no_plots:
        from .study_plots import plot_study

        for path in plot_study(args.out):
            print(f"  plot {path}")
    print(f"  table {args.out / 'results.csv'} (and results.parquet, spectra.csv)")
    return 1 if counts["lost"] else 0


def add_study_command(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser("study", help="run a study file: sweeps and Monte-Carlo runs on Dask, one table out",
                              description="Run every co-simulation of a study file (docs/studies.md) on a Dask "
                                          "cluster and tabulate the answers: OUT/results.csv and .parquet (one row "
                                          "per run), OUT/spectra.csv, OUT/series/*.nc, plots. Runs already in "
                                          "OUT/runs are read back, not run again: an interrupted study resumes.")
    sub.add_argument("study", type=Path, metavar="STUDY.toml", help="the study file")
    sub.add_argument("--out", type=Path, default=Path("results") / "study", metavar="DIR",
                     help="output folder (default %(default)s)")
    where = sub.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=None, metavar="N",
                       help="worker processes of the local Dask cluster (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    sub.add_argument("--retry-failed", action="store_true", help="run the failed runs again (default: read back)")
    sub.add_argument("--dry-run", action="store_true", help="check the study file and count its runs, run nothing")
    sub.add_argument("--no-plots", action="store_true", help="skip the PNG figures (default: plot; needs matplotlib)")
    sub.add_argument("--quiet", action="store_true", help="no progress bars")
    sub.set_defaults(run=study)


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value

# ---- excitation: profile CSVs for the contact's roughness tables --------------------------------------------
def write_excitation(args: argparse.Namespace, x, r, what: str, title: str, header: tuple[str, str] = ("x", "r"),
                     bands: tuple | None = None) -> int:
    """Write the profile CSV (and the plot if asked) and print one line: the file, its points and `what` it is."""
    path = write_profile(args.out, x, r, header=header)
    plotted = ""
    if args.plot:
        try:
            plotted = f"; plotted {plot_profile(args.plot, x, r, title, f'{header[0]} (m)', bands)}"
        except ImportError as err:
            raise ValueError(str(err)) from None
    print(f"wrote {path} ({len(x)} points, header {','.join(header)}): {what}{plotted}")
    return 0


def excitation_spectrum(args: argparse.Namespace) -> int:
    """A random-phase rail roughness with the band levels of a file or a built-in spectrum."""
    wavelengths, levels = read_band_spectrum(args.levels) if args.levels else named_spectrum(args.named)
    x, r = roughness_from_spectrum(wavelengths, levels, args.length, args.dx, args.seed)
    achieved = analysed_levels(r, args.dx, wavelengths)
    bands = ", ".join(f"{w:.4g} m {level:.2f}" for w, level in zip(wavelengths, achieved))
    return write_excitation(args, x, r, f"rail roughness, rms {r.std() * 1e6:.3g} um, seed {args.seed}; band levels "
                                        f"achieved (dB re 1 um): {bands} (largest difference from the input "
                                        f"{abs(achieved - levels).max():.1e} dB)",
                            f"rail roughness from {args.levels or args.named}", bands=(wavelengths, levels, achieved))


def excitation_dip(args: argparse.Namespace) -> int:
    """A dipped rail joint of a depth and a length or total dip angle."""
    x, r = dipped_joint(args.depth, length=args.length, angle=args.angle, at=args.at, dx=args.dx)
    length = args.length if args.length is not None else 4 * args.depth / args.angle
    return write_excitation(args, x, r, f"dipped joint at x = {args.at:g} m, depth {args.depth * 1e3:g} mm over "
                                        f"{length:g} m, total dip angle {dip_angle(args.depth, length) * 1e3:.4g} mrad",
                            "dipped joint")


def excitation_weld(args: argparse.Namespace) -> int:
    """A raised-cosine weld bump or dip."""
    x, r = weld(args.height, args.length, at=args.at, dx=args.dx)
    return write_excitation(args, x, r, f"weld at x = {args.at:g} m, height {args.height * 1e3:g} mm over "
                                        f"{args.length:g} m", "weld")


def excitation_flat(args: argparse.Namespace) -> int:
    """A wheel flat over one circumference (header s,r)."""
    s, r = wheel_flat(args.length, args.radius, rounded=args.rounded, ds=args.ds, radius_deficit=args.radius_deficit)
    kind = "rounded" if args.rounded else "fresh (radius deficit)" if args.radius_deficit else "fresh"
    return write_excitation(args, s, r, f"{kind} wheel flat {args.length * 1e3:g} mm long, depth {-r.min() * 1e3:.4g} "
                                        f"mm, centred at s = pi R on the circumference 2 pi R = {s[-1]:.6g} m",
                            f"{kind} wheel flat", header=("s", "r"))


def excitation_track(args: argparse.Namespace) -> int:
    """A long-wavelength vertical track irregularity of an ORE B176 class."""
    x, r = track_irregularity(args.psd_class, args.length, args.dx, args.seed)
    return write_excitation(args, x, r, f"ORE B176 {args.psd_class}-disturbance vertical irregularity, rms "
                                        f"{r.std() * 1e3:.3g} mm over wavelengths {2 * args.dx:g} to {args.length:g} m, "
                                        f"seed {args.seed}", f"track irregularity, ORE B176 {args.psd_class}")


def add_excitation_outputs(parser: argparse.ArgumentParser, header: str) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.csv",
                        help=f"the profile, CSV with header {header} (m), written atomically (required)")
    parser.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                        help="also plot it (needs matplotlib) (default: no plot)")


def add_record_options(parser: argparse.ArgumentParser, length: str) -> None:
    """The random record's length (`length`: what it sets), step and seed."""
    parser.add_argument("--length", type=float, required=True, metavar="M", help=f"record length, m: {length} (required)")
    parser.add_argument("--dx", type=float, required=True, metavar="M",
                        help="sampling step, m: the shortest wavelength is 2 dx (required)")
    parser.add_argument("--seed", type=int, required=True, metavar="N",
                        help="seed of the random phases (numpy default_rng): the same seed, the same profile (required)")


def add_rail_defect_options(parser: argparse.ArgumentParser, command: Callable[[argparse.Namespace], int]) -> None:
    """A rail defect's position, sampling step and outputs, and the function that makes it."""
    parser.add_argument("--at", type=float, default=0.0, metavar="M",
                        help="position of the defect's centre along the rail, m (default %(default)s)")
    parser.add_argument("--dx", type=float, default=DEFAULT_STEP, metavar="M",
                        help="sampling step, m, at most a quarter of the defect's length (default %(default)s)")
    add_excitation_outputs(parser, "x,r")
    parser.set_defaults(run=command)


def add_excitation_commands(commands: argparse._SubParsersAction) -> None:
    """The ``excitation`` command and its sub-commands over railgreen.excitation."""
    excitation = commands.add_parser(
        "excitation", help="roughness and defect profiles (CSV) for the contact's --roughness",
        description="Standard excitations as profile CSVs that 'railgreen build contact --roughness' reads: r > 0 is "
                    "a bump toward the other body, r < 0 a dip (docs/excitations.md).")
    kinds = excitation.add_subparsers(dest="kind", required=True, metavar="KIND")
    sub = kinds.add_parser("spectrum", help="rail roughness with the levels of a one-third-octave band spectrum",
                           description="A random-phase rail roughness whose one-third-octave band levels are exactly "
                                       "the given ones (each band's power on the FFT bins inside it).")
    source = sub.add_mutually_exclusive_group(required=True)
    source.add_argument("--levels", type=Path, metavar="FILE.csv",
                        help="band spectrum, CSV with header wavelength_m,level_dB (m, dB re 1 um; exact or nominal "
                             "band centres, any order)")
    source.add_argument("--named", choices=tuple(NAMED_SPECTRA),
                        help="a built-in spectrum instead: " + "; ".join(f"{name}: {source_text}" for name, (*_, source_text)
                                                                         in NAMED_SPECTRA.items()))
    add_record_options(sub, "every band needs about 13 of its wavelengths in it")
    add_excitation_outputs(sub, "x,r")
    sub.set_defaults(run=excitation_spectrum)
    sub = kinds.add_parser("dip", help="a dipped rail joint (two straight ramps)",
                           description="A dipped rail joint: two straight ramps meeting at the joint, given by its "
                                       "depth and its length or total dip angle (angle = 4 depth / length).")
    sub.add_argument("--depth", type=float, required=True, metavar="M", help="depth of the dip, m (required)")
    size = sub.add_mutually_exclusive_group(required=True)
    size.add_argument("--length", type=float, metavar="M", help="total length of the dip, m")
    size.add_argument("--angle", type=float, metavar="RAD", help="total dip angle 2 alpha, rad (Jenkins' P2 input)")
    add_rail_defect_options(sub, excitation_dip)
    sub = kinds.add_parser("weld", help="a weld: a raised-cosine bump or dip",
                           description="A weld: r = (height / 2)(1 + cos(2 pi (x - at) / length)) over its length.")
    sub.add_argument("--height", type=float, required=True, metavar="M",
                     help="height, m: > 0 a bump, < 0 a dip (required)")
    sub.add_argument("--length", type=float, required=True, metavar="M", help="length of the weld, m (required)")
    add_rail_defect_options(sub, excitation_weld)
    sub = kinds.add_parser("flat", help="a wheel flat over one circumference (wheel-fixed, header s,r)",
                           description="A wheel flat over one circumference, centred at s = pi R, as the roughness "
                                       "a point contact under the wheel centre takes (a fresh flat: the path of a "
                                       "rigid wheel's centre pivoting on its edges); the last row s = 2 pi R repeats "
                                       "the first r (periodic).")
    sub.add_argument("--length", type=float, required=True, metavar="M", help="length of the flat's chord, m (required)")
    sub.add_argument("--radius", type=float, required=True, metavar="M", help="wheel radius, m (required)")
    sub.add_argument("--rounded", action="store_true",
                     help="a rounded flat (raised cosine of the fresh flat's depth and length) (default: fresh)")
    sub.add_argument("--radius-deficit", action="store_true",
                     help="a fresh flat as the wheel's radius deficit instead of its centre's path (default: the path)")
    sub.add_argument("--ds", type=float, default=DEFAULT_STEP, metavar="M",
                     help="largest step in rolled distance, m, at most a quarter of the flat (default %(default)s)")
    add_excitation_outputs(sub, "s,r")
    sub.set_defaults(run=excitation_flat)
    sub = kinds.add_parser("track-psd", help="long-wavelength vertical track irregularity (ORE B176 spectrum)",
                           description="A random-phase vertical track irregularity of the ORE B176 power spectral "
                                       "density, low or high disturbance.")
    sub.add_argument("--class", dest="psd_class", choices=tuple(TRACK_PSD_A_V), required=True,
                     help="low or high disturbance (required)")
    add_record_options(sub, "the longest wavelength present")
    add_excitation_outputs(sub, "x,r")
    sub.set_defaults(run=excitation_track)


# ---- the parser -----------------------------------------------------------------------------------------
def command_parser() -> Parser:
    """The railgreen command's parser: every sub-command sets ``run``, the function that does it."""
    parser = Parser(prog="railgreen", description=__doc__.splitlines()[0],
                    epilog="Run 'railgreen COMMAND --help' for a command's options, their units and defaults.")
    parser.add_argument("--version", action="version", version=f"railgreen {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_build_commands(commands.add_parser("build", help="build an FMU or an SSP system from a track file",
                                           description="Build an FMU (or an SSP system) from a track file: kernel "
                                                       "(cached) -> FMU -> validated with fmpy."))
    sub = commands.add_parser("reproduce", help="the paper's figures and numbers (Figs. 3-15)",
                              description="Reproduce every result of the paper on a track file: DIR/results.json, "
                                          "DIR/fig03_*.png ... fig15_*.png, and on the paper's track a table against "
                                          "its numbers.")
    sub.add_argument("--track", type=Path, default=default_track_path(), metavar="FILE.toml",
                     help="track description (default: the paper's track, %(default)s)")
    sub.add_argument("--out", type=Path, default=Path("results"), metavar="DIR", help="output folder (default %(default)s)")
    sub.add_argument("--no-plots", action="store_true", help="skip the PNG figures (default: plot; needs matplotlib)")
    sub.set_defaults(run=reproduce)
    sub = commands.add_parser("info", help="what a railgreen FMU holds: variables, units, kernel, band, accuracy",
                              description="Print a railgreen FMU's variables (causality, unit, start, description), "
                                          "its kernel's settings, band and measured accuracy, its runtime, platforms "
                                          "and FMI version, and for a RailContact FMU the contract and static forces.")
    sub.add_argument("fmu", type=Path, metavar="FMU", help="the FMU file (.fmu)")
    sub.set_defaults(run=info)
    sub = commands.add_parser("validate", help="fmpy's checks of an FMU and a short run",
                              description="fmpy's validate_fmu, then simulate_fmu of a few steps of the default "
                                          "experiment; exit status 1 if there is any problem.")
    sub.add_argument("fmu", type=Path, metavar="FMU", help="the FMU file (.fmu)")
    sub.add_argument("--steps", type=int, default=10, metavar="N",
                     help="steps of the default experiment's step size to simulate (default %(default)s)")
    sub.set_defaults(run=validate)
    add_excitation_commands(commands)
    add_study_command(commands)
    return parser


def add_build_commands(build: argparse.ArgumentParser) -> None:
    products = build.add_subparsers(dest="product", required=True, metavar="PRODUCT")
    sub = products.add_parser("railtrack", help="the RailTrack FMU: contact forces in, rail displacements out",
                              description="The RailTrack FMU: the rail under N moving contact forces (and fixed "
                                          "observers), FMI 2.0 or 3.0, native or Python runtime.")
    add_kernel_options(sub)
    add_contact_options(sub, observers=True)
    add_runtime_options(sub)
    add_fmi_option(sub)
    sub.add_argument("--system", choices=("rail",), default=None,
                     help="also pack the SSP of the rail alone (PATH.ssp beside PATH.fmu) (default: none)")
    add_out_option(sub, DIST / "RailTrack.fmu", "the FMU")
    sub.set_defaults(run=build_railtrack)
    sub = products.add_parser("contact", help="the RailContact FMU: the rail carrying the wheel contacts",
                              description="The RailContact FMU: the rail carrying the wheel contacts (and, by "
                                          "contract, the unsprung masses and primary suspensions) for vehicle models "
                                          "that exchange kinematics and forces.")
    sub.add_argument("--contract", choices=CONTRACTS, required=True,
                     help="suspension (the FMU carries wheels and primary suspensions), wheel (wheels and Hertz "
                          "contacts) or hertz (the contacts alone) (required)")
    add_kernel_options(sub)
    add_contact_options(sub)
    add_roughness_option(sub)
    add_runtime_options(sub)
    add_fmi_option(sub)
    add_out_option(sub, DIST / "RailContact.fmu", "the FMU")
    sub.set_defaults(run=build_contact)
    sub = products.add_parser("wheel", help="the reference Wheel FMU (unsprung mass, Hertz contact)",
                              description="The reference Wheel FMU (Python runtime): a rigid unsprung wheel on the "
                                          "RailTrack FMU through a nonlinear Hertz contact. The options are its "
                                          "parameters' start values (a master may set others).")
    sub.add_argument("--dt", type=float, default=KernelSettings().dt, metavar="S",
                     help="communication step the master uses (the rail kernel's dt), s (default %(default)s)")
    add_wheel_options(sub)
    add_out_option(sub, DIST / "Wheel.fmu", "the FMU")
    sub.set_defaults(run=build_wheel)
    add_system_commands(products.add_parser("system", help="an SSP system: rail and wheel or vehicle FMUs",
                                            description="An SSP system of railgreen FMUs and the wheels or example "
                                                        "vehicles (railgreen.vehicles) that run on them."))


def add_system_commands(system: argparse.ArgumentParser) -> None:
    systems = system.add_subparsers(dest="name", required=True, metavar="SYSTEM")
    for name, text in COUPLED_SYSTEMS.items():
        sub = systems.add_parser(name, help=text, description=f"The {name} SSP: {text} (SSP components rail, "
                                                               f"wheel1[, wheel2]).")
        add_kernel_options(sub)
        add_coupling_options(sub)
        add_wheel_options(sub)
        add_runtime_options(sub, platforms=False)
        add_out_option(sub, DIST / f"{name}.ssp", "the SSP (the FMUs beside it: <stem>_RailTrack.fmu, <stem>_Wheel.fmu)")
        sub.set_defaults(run=build_coupled)
    for name, contract in VEHICLE_SYSTEMS.items():
        text = f"a RailContact FMU of contract {contract} and the example vehicle {CONTRACT_MODELS[contract]}"
        sub = systems.add_parser(name, help=text, description=f"The {name} SSP: {text} (2 contacts).")
        add_kernel_options(sub)
        add_vehicle_speed_option(sub)
        add_roughness_option(sub)
        add_runtime_options(sub)
        add_out_option(sub, DIST / f"{name}.ssp", "the SSP (beside it <stem>_RailContact.fmu and <stem>_vehicles/)")
        sub.set_defaults(run=build_vehicle_system)


def add_vehicle_speed_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--speed", type=float, default=VehicleParameters().speed, metavar="M/S",
                        help="the vehicle's speed, m/s (its parameter in the SSP) (default %(default)s)")


def run(parser: argparse.ArgumentParser, command: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """command(args); a user's mistake (a bad value, file or track: ValueError, OSError) is one line on stderr,
    exit status 2."""
    try:
        return command(args)
    except BrokenPipeError:  # the reader of the output (e.g. head) has gone: stop quietly (Python's signal docs)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (ValueError, OSError) as err:  # TrackParameterError, KernelFileError, RoughnessFileError are ValueErrors
        parser.exit(2, f"{parser.prog}: error: {one_line(err)}\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = command_parser()
    args = parser.parse_args(argv)
    return run(parser, args.run, args)


__all__ = ["add_contact_options", "add_excitation_commands", "add_coupling_options", "add_fmi_option",
           "add_kernel_options", "add_out_option", "add_roughness_option", "add_runtime_options", "add_wheel_options", "build_contact", "build_coupled",
           "build_railtrack", "build_vehicle_system", "build_wheel", "command_parser", "kernel_lines", "main", "run"]
