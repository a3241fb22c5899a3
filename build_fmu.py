"""Build the RailTrack FMU (FMI 2.0 co-simulation) from a track file: kernel (cached) -> FMU -> validated.

    python build_fmu.py [--track FILE.toml] [--contacts N] [--observers X,...] [--out PATH.fmu]
                        [--dt S] [--memory S] [--range M] [--grid-step M] [--cache-dir DIR]
                        [--runtime native|python]

Defaults: the paper's track, one contact, no observer, dist/RailTrack.fmu, dt = 1/40000 s,
memory 0.1 s, influence range 6 m, the native runtime (the Python one where no C compiler exists). The run prints what it built and the kernel's measured accuracy.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import shutil
import string
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

import pythonfmu
from railgreen import TrackParameters, __version__, default_track_path
from railgreen.contact import WheelParameters
from railgreen.kernel import KernelSettings
from railgreen.kernel_build import cached_kernel

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "fmu_src"))
from native_build import KERNEL_FILE, compile_library, config_header, source_files, write_kernel_bin  # noqa: E402
from railtrack_variables import Variable, railtrack_variables  # noqa: E402
from wheel_variables import WHEEL_PARAMETERS, wheel_variables  # noqa: E402

CORE = ROOT / "core"
RUNTIME_MODULES = {"kernel.py": CORE / "kernel.py", "streaming.py": CORE / "streaming.py",
                   "variables.py": ROOT / "fmu_src" / "railtrack_variables.py",
                   "fmi_adapter.py": ROOT / "fmu_src" / "fmi_adapter.py"}
WHEEL_MODULES = {**RUNTIME_MODULES, "contact.py": CORE / "contact.py",
                 "wheel_variables.py": ROOT / "fmu_src" / "wheel_variables.py"}
UNITS = {"s": {"s": "1"}, "m": {"m": "1"}, "N": {"kg": "1", "m": "1", "s": "-2"}, "m/N": {"kg": "-1", "s": "2"},
         "kg": {"kg": "1"}, "m/s": {"m": "1", "s": "-1"}, "N/m1.5": {}}  # N/m^1.5 has no integer base-unit form
LOG_CATEGORIES = {"logStatusWarning": "warnings", "logStatusDiscard": "refused steps", "logStatusError": "errors",
                  "logStatusFatal": "fatal errors", "logAll": "all messages"}


def model_description(variables: list[Variable], model_name: str, model_identifier: str, guid: str, dt: float,
                      description: str, source_files: tuple[str, ...] = ()) -> bytes:
    """The FMI 2.0 modelDescription.xml, generated from the variable list (value reference = position).

    source_files: the C sources in sources/ of a native FMU (then no Python is needed to run it)."""
    native = bool(source_files)
    tool = "native C runtime" if native else f"pythonfmu {pythonfmu.__version__}"
    root = Element("fmiModelDescription", fmiVersion="2.0", modelName=model_name, guid=guid,
                   description=description, author="railgreen", version=__version__,
                   generationTool=f"railgreen {__version__} ({tool})",
                   generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   variableNamingConvention="structured", numberOfEventIndicators="0")
    cosim = SubElement(root, "CoSimulation", modelIdentifier=model_identifier,
                       needsExecutionTool="false" if native else "true",
                       canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false",
                       canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                       canGetAndSetFMUstate="true", canSerializeFMUstate="true", providesDirectionalDerivative="false")
    if native:
        files = SubElement(cosim, "SourceFiles")
        for name in source_files:
            SubElement(files, "File", name=name)
    units = SubElement(root, "UnitDefinitions")
    used = {v.unit for v in variables if v.unit}
    for name, base in UNITS.items():
        if name in used:
            unit = SubElement(units, "Unit", name=name)
            if base:
                SubElement(unit, "BaseUnit", **base)
    categories = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(categories, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime="0.2", stepSize=repr(dt))
    model_vars = SubElement(root, "ModelVariables")
    for vr, var in enumerate(variables):
        attrib = {"name": var.name, "valueReference": str(vr), "description": var.description,
                  "causality": var.causality, "variability": var.variability}
        if var.initial:
            attrib["initial"] = var.initial
        node = SubElement(model_vars, "ScalarVariable", **attrib)
        typed = {}
        if var.unit:
            typed["unit"] = var.unit
        if var.start is not None:
            typed["start"] = str(var.start).lower() if var.kind == "Boolean" else repr(float(var.start))
        SubElement(node, var.kind, **typed)
    index = {var.name: str(i + 1) for i, var in enumerate(variables)}
    structure = SubElement(root, "ModelStructure")
    outputs = SubElement(structure, "Outputs")
    initial = SubElement(structure, "InitialUnknowns")
    exact = [index[v.name] for v in variables if v.causality == "parameter"]
    for var in variables:
        if var.causality != "output":
            continue
        direct = [index[v.name] for v in variables if v.causality == "input" and v.attribute in var.depends]
        SubElement(outputs, "Unknown", index=index[var.name], dependencies=" ".join(direct),
                   dependenciesKind=" ".join(["dependent"] * len(direct)))
        at_start = [index[v.name] for v in variables if v.causality == "input"] + exact
        SubElement(initial, "Unknown", index=index[var.name], dependencies=" ".join(at_start),
                   dependenciesKind=" ".join(["dependent"] * len(at_start)))
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


def _compile_status_shim(out: Path, inner_name: str) -> None:
    """Compile fmu_src/status_shim.c (fmi2Discard of a refused step -> fmi2Error) into ``out``."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    command = ["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", f"-I{headers}", f'-DINNER_LIBRARY="{inner_name}"',
               str(ROOT / "fmu_src" / "status_shim.c"), "-o", str(out), "-ldl"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"compiling the status shim failed:\n{' '.join(command)}\n{result.stderr}")


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU: the slave template and its class, vendored modules, resources, variables."""

    name: str  # model name and class name in the template ("RailTrack", "Wheel")
    template: Path
    modules: dict[str, Path]  # vendored runtime: file name in the package -> source
    resources: dict[str, Path | str]  # resource file name -> source file or text
    variables: list[Variable]
    description: str
    step: float  # default experiment step size, s


VENDORED_IMPORTS = (("from railgreen.", "from {pkg}."), ("from railtrack_variables ", "from {pkg}.variables "),
                    ("from wheel_variables ", "from {pkg}.wheel_variables "), ("from fmi_adapter ", "from {pkg}.fmi_adapter "))


def _vendor(text: str, package: str) -> str:
    """Point a module's imports at the FMU's own runtime package."""
    for old, new in VENDORED_IMPORTS:
        text = text.replace(old, new.format(pkg=package))
    return text


def _stage(staging: Path, spec: FmuSpec, tag: str) -> Path:
    """Write the slave module, the vendored runtime package and the resources into ``staging``."""
    package = f"rgrt_{tag}"
    (staging / package).mkdir()
    (staging / package / "__init__.py").write_text(f'"""railgreen runtime vendored into one {spec.name} FMU."""\n')
    for name, source in spec.modules.items():
        (staging / package / name).write_text(_vendor(source.read_text(), package))
    slave = spec.template.read_text()
    declaration = f"class {spec.name}(Fmi2Slave):"
    if declaration not in slave:
        raise RuntimeError(f"{spec.template} no longer declares {declaration!r}")
    slave = _vendor(slave, package).replace(declaration, f"class {spec.name}_{tag}(Fmi2Slave):")
    script = staging / f"{spec.name.lower()}_{tag}.py"
    script.write_text(slave)
    for name, source in spec.resources.items():
        if isinstance(source, Path):
            shutil.copy2(source, staging / name)
        else:
            (staging / name).write_text(source)
    return script


def _package(spec: FmuSpec, tag: str, out: Path) -> tuple[str, list[str]]:
    """Build the FMU with pythonfmu, then replace the model description and wrap the binary in the status shim."""
    from fmpy.validation import validate_fmu

    model_identifier = f"{spec.name}_{tag}"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="railgreen_fmu_") as tmp:
        staging = Path(tmp) / "stage"
        staging.mkdir()
        script = _stage(staging, spec, tag)
        built = Path(tmp) / f"{model_identifier}.fmu"
        extra = [staging / f"rgrt_{tag}"] + [staging / name for name in spec.resources]
        pythonfmu.FmuBuilder.build_FMU(script, dest=built, project_files=extra)
        guid = _guid(model_identifier)
        xml = model_description(spec.variables, spec.name, model_identifier, guid, spec.step, spec.description)
        binary = f"binaries/linux64/{model_identifier}.so"
        inner = f"{model_identifier}_python.so"
        shim = Path(tmp) / "shim.so"
        _compile_status_shim(shim, inner)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(built) as src, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename == binary:
                    dst.writestr(f"binaries/linux64/{inner}", src.read(item.filename))
                elif item.filename != "modelDescription.xml" and not item.filename.startswith("binaries/win64/"):
                    dst.writestr(item, src.read(item.filename))  # win64 is left out: built and tested on linux64 only
            dst.write(shim, binary)
            dst.writestr("modelDescription.xml", xml)
        partial.replace(out)
    return model_identifier, validate_fmu(str(out))


def _guid(model_identifier: str) -> str:
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"railgreen:{model_identifier}")) + "}"


def _package_native(spec: FmuSpec, tag: str, out: Path, kernel_file: Path, contacts: int,
                    observers: tuple[float, ...], kernel_hash: str) -> tuple[str, list[str]]:
    """Build the FMU with the native C runtime: sources/ (with the generated configuration), the compiled
    binaries/linux64 library, resources/kernel.bin; no Python is needed to run it."""
    from fmpy.validation import validate_fmu

    model_identifier = f"{spec.name}_{tag}"
    guid = _guid(model_identifier)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="railgreen_native_") as tmp:
        sources = Path(tmp) / "sources"
        sources.mkdir()
        for source in source_files():
            shutil.copy2(source, sources / source.name)
        (sources / "railtrack_config.h").write_text(
            config_header(spec.variables, guid, kernel_hash, contacts, observers))
        library = Path(tmp) / f"{model_identifier}.so"
        compile_library(sources, library)
        kernel_bin = Path(tmp) / KERNEL_FILE
        write_kernel_bin(kernel_file, kernel_bin)
        c_files = tuple(sorted(p.name for p in sources.glob("*.c")))
        xml = model_description(spec.variables, spec.name, model_identifier, guid, spec.step, spec.description,
                                source_files=c_files)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.writestr("modelDescription.xml", xml)
            fmu.write(library, f"binaries/linux64/{model_identifier}.so")
            fmu.write(kernel_bin, f"resources/{KERNEL_FILE}")  # the configuration is compiled in
            for source in sorted(sources.iterdir()):
                fmu.write(source, f"sources/{source.name}")
        partial.replace(out)
    return model_identifier, validate_fmu(str(out))


RUNTIMES = ("python", "native")


def default_runtime() -> str:
    """"native" (compiled C: robust, fast, no Python in the host) where a C compiler exists, else "python"."""
    return "native" if shutil.which("cc") else "python"


def _resolved_runtime(runtime: str | None) -> str:
    if runtime is None:
        runtime = default_runtime()
        if runtime == "python":
            print("no C compiler (cc) found: building the Python (pythonfmu) runtime instead of the native one; "
                  "install a C compiler (e.g. Debian's gcc) for the native runtime", file=sys.stderr)
    if runtime not in RUNTIMES:
        raise ValueError(f"--runtime must be one of {RUNTIMES}, got {runtime!r}")
    return runtime


def build_railtrack_fmu(track_file: Path = default_track_path(), contacts: int = 1,
                        observers: tuple[float, ...] = (), out: Path = ROOT / "dist" / "RailTrack.fmu",
                        settings: KernelSettings = KernelSettings(), cache_dir: Path = ROOT / ".cache" / "kernels",
                        initial_positions: tuple[float, ...] | None = None, progress: bool = True,
                        runtime: str | None = None) -> dict:
    """Build and validate a RailTrack FMU; returns a summary (paths, sizes, accuracy, timings).

    runtime: "native" (compiled C, needs no Python in the host; the default where a C compiler exists) or
    "python" (pythonfmu, numpy; the fallback)."""
    if contacts < 1:
        raise ValueError(f"--contacts must be >= 1, got {contacts}")
    runtime = _resolved_runtime(runtime)
    started = time.perf_counter()
    track = TrackParameters.from_toml(track_file)
    kernel, kernel_file = cached_kernel(track, settings, cache_dir, progress=progress)
    positions = tuple(initial_positions) if initial_positions else tuple(-2.5 * i for i in range(contacts))
    if len(positions) != contacts:
        raise ValueError(f"{len(positions)} initial positions for {contacts} contacts")
    tag_source = json.dumps([kernel.metadata["kernel_hash"], contacts, list(observers), list(positions), __version__,
                             runtime])
    tag = hashlib.sha256(tag_source.encode()).hexdigest()[:10]
    config = {"contacts": contacts, "observers": list(observers), "initial_positions": list(positions),
              "kernel_hash": kernel.metadata["kernel_hash"]}
    accuracy = kernel.metadata["accuracy"]["max_error_over_peak"]
    spec = FmuSpec(
        name="RailTrack", template=ROOT / "fmu_src" / "railtrack_slave.py", modules=RUNTIME_MODULES,
        resources={"kernel.npz": kernel_file, "railtrack.json": json.dumps(config, indent=2)},
        variables=railtrack_variables(contacts, tuple(observers), positions), step=settings.dt,
        description=(f"Rail on discrete sleepers (track {track.content_hash()[:12]}), {contacts} contact(s); kernel "
                     f"dt {settings.dt} s, memory {settings.memory} s, range {settings.influence_range} m, band 0-"
                     f"{settings.f_max} Hz, interpolation error {accuracy:.1e} of peak"))
    if runtime == "native":
        model_identifier, problems = _package_native(spec, tag, out, kernel_file, contacts, tuple(observers),
                                                     kernel.metadata["kernel_hash"])
    else:
        model_identifier, problems = _package(spec, tag, out)
    return {"fmu": str(out), "bytes": Path(out).stat().st_size, "model_identifier": model_identifier,
            "runtime": runtime, "kernel_file": str(kernel_file), "kernel_accuracy": accuracy, "kernel_bytes": kernel.metadata["stored_bytes"],
            "kernel_build_seconds": kernel.metadata.get("build_seconds"),
            "peak_at_range": kernel.metadata["peak_at_range_over_peak"], "seconds": time.perf_counter() - started,
            "problems": problems}


def build_wheel_fmu(out: Path = ROOT / "dist" / "Wheel.fmu", step: float = KernelSettings().dt) -> dict:
    """Build and validate the reference Wheel FMU (Hertz contact, implicit or naive coupling)."""
    tag = hashlib.sha256(json.dumps(["wheel", __version__, step]).encode()).hexdigest()[:10]
    spec = FmuSpec(name="Wheel", template=ROOT / "fmu_src" / "wheel_slave.py", modules=WHEEL_MODULES, resources={},
                   variables=wheel_variables(step), step=step,
                   description="Rigid unsprung wheel mass on the rail through a nonlinear Hertz contact (railgreen)")
    model_identifier, problems = _package(spec, tag, out)
    return {"fmu": str(out), "bytes": Path(out).stat().st_size, "model_identifier": model_identifier,
            "problems": problems}


SYSTEMS = {"rail": (ROOT / "examples" / "ssp" / "rail.ssd", ("RailTrack.fmu",)),
           "one_wheel": (ROOT / "examples" / "ssp" / "one_wheel.ssd", ("RailTrack.fmu", "Wheel.fmu")),
           "bogie": (ROOT / "examples" / "ssp" / "bogie.ssd", ("RailTrack.fmu", "Wheel.fmu"))}


def build_ssp(system: str, out: Path, fmus: dict[str, Path], fields: dict[str, str] | None = None) -> Path:
    """Pack examples/ssp/<system>.ssd (its ${...} fields filled in) with the FMUs it names into an .ssp file."""
    ssd, needed = SYSTEMS[system]
    missing = set(needed) - set(fmus)
    if missing:
        raise ValueError(f"system {system!r} needs FMUs {sorted(missing)}")
    text = string.Template(ssd.read_text()).substitute(fields or {})
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr("SystemStructure.ssd", text)
        for name in needed:
            ssp.write(fmus[name], f"resources/{name}")
    partial.replace(out)
    return out


def build_coupled_system(system: str, out: Path, wheel: WheelParameters = WheelParameters(), wheelbase: float = 2.5,
                         implicit: bool = True, cross_coupling: bool = True, track_file: Path = default_track_path(),
                         settings: KernelSettings = KernelSettings(), cache_dir: Path = ROOT / ".cache" / "kernels",
                         progress: bool = True, runtime: str | None = None) -> dict:
    """RailTrack + Wheel FMUs and the one_wheel or bogie SSP (components rail, wheel1[, wheel2])."""
    if wheelbase <= 0:
        raise ValueError(f"--wheelbase must be > 0 m, got {wheelbase}")
    n = 1 if system == "one_wheel" else 2
    positions = (wheel.x0, wheel.x0 - wheelbase)[:n]
    out = Path(out)
    rail = build_railtrack_fmu(track_file, n, (), out.with_name(out.stem + "_RailTrack.fmu"), settings, cache_dir,
                               positions, progress, runtime)
    wheel_fmu = build_wheel_fmu(out.with_name(out.stem + "_Wheel.fmu"), settings.dt)
    fields = {name.upper(): repr(float(getattr(wheel, name))) for name, *_ in WHEEL_PARAMETERS}
    fields.update(X0_REAR=repr(float(wheel.x0 - wheelbase)), IMPLICIT=str(implicit).lower(),
                  CROSS_COUPLING=str(cross_coupling).lower())
    for i in (1, 2):  # the naive wheel reads the rail's w; the implicit one does not need it
        fields[f"W_CONNECTION_{i}"] = "" if implicit else (
            f'      <ssd:Connection startElement="rail" startConnector="w[{i}]" endElement="wheel{i}" endConnector="w"/>')
    ssp = build_ssp(system, out, {"RailTrack.fmu": Path(rail["fmu"]), "Wheel.fmu": Path(wheel_fmu["fmu"])}, fields)
    return {"ssp": str(ssp), "rail": rail, "wheel": wheel_fmu, "problems": rail["problems"] + wheel_fmu["problems"]}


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
    parser.add_argument("--cache-dir", type=Path, default=ROOT / ".cache" / "kernels", help="kernel cache")
    parser.add_argument("--system", choices=sorted(SYSTEMS), help="also pack an SSP system (--out then names the .ssp)")
    parser.add_argument("--model", choices=["railtrack", "wheel"], default="railtrack", help="which FMU to build")
    parser.add_argument("--wheelbase", type=float, default=2.5, help="bogie wheelbase, m (--system bogie)")
    parser.add_argument("--naive", action="store_true", help="coupled systems: naive explicit exchange of w")
    parser.add_argument("--runtime", choices=RUNTIMES, default=None,
                        help="RailTrack runtime: native (compiled C, no Python in the host; the default where a C "
                             "compiler exists) or python (pythonfmu)")
    for name, unit, default, text in WHEEL_PARAMETERS:
        parser.add_argument(f"--{name.replace('_', '-')}", type=float, default=default, help=f"wheel {text}, {unit}")
    args = parser.parse_args(argv)
    settings = KernelSettings(dt=args.dt, memory=args.memory, influence_range=args.range, grid_step=args.grid_step)
    if args.model == "wheel":
        out = args.out if args.out.name != "RailTrack.fmu" else args.out.with_name("Wheel.fmu")
        summary = build_wheel_fmu(out, args.dt)
        print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, model identifier {summary['model_identifier']})")
        print(f"  fmpy validate: {'no problems' if not summary['problems'] else summary['problems']}")
        return 1 if summary["problems"] else 0
    if args.system in ("one_wheel", "bogie"):
        wheel = WheelParameters(**{name: getattr(args, name) for name, *_ in WHEEL_PARAMETERS})
        summary = build_coupled_system(args.system, args.out, wheel, args.wheelbase, not args.naive, True,
                                       args.track, settings, args.cache_dir, runtime=args.runtime)
        print(f"packed {summary['ssp']} (rail {summary['rail']['model_identifier']}, wheel "
              f"{summary['wheel']['model_identifier']}); fmpy validate: {summary['problems'] or 'no problems'}")
        return 1 if summary["problems"] else 0
    fmu_out = args.out.with_suffix(".fmu") if args.system else args.out
    summary = build_railtrack_fmu(args.track, args.contacts, args.observers, fmu_out, settings, args.cache_dir,
                                  args.positions, runtime=args.runtime)
    if args.system:
        print(f"packed {build_ssp(args.system, args.out, {'RailTrack.fmu': Path(summary['fmu'])})}")
    print(f"built {summary['fmu']} ({summary['bytes'] / 1e6:.2f} MB, {summary['runtime']} runtime, model identifier "
          f"{summary['model_identifier']})")
    print(f"  kernel {summary['kernel_file']}: {summary['kernel_bytes'] / 1e6:.2f} MB, measured interpolation error "
          f"{summary['kernel_accuracy']:.2e} of the kernel peak")
    print(f"  contributions beyond +-{settings.influence_range} m are dropped; there the kernel is still "
          f"{summary['peak_at_range']:.1%} of its peak (use --range for widely spaced contacts)")
    print(f"  {summary['seconds']:.1f} s in all; fmpy validate: {'no problems' if not summary['problems'] else ''}")
    for problem in summary["problems"]:
        print(f"  PROBLEM: {problem}")
    return 1 if summary["problems"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
