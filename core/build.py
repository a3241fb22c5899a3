"""railgreen.build: track file -> kernel (cached) -> FMU(s) and SSP systems, validated.

Small functions with keyword arguments, as ``railgreen build`` (railgreen.cli, the command line) calls them:

* :func:`build_railtrack_fmu`, :func:`build_wheel_fmu`, :func:`build_coupled_system`: whole products;
* :func:`pack_native` (compiled C, no Python in the host) and :func:`pack_python` (pythonfmu): one FMU
  of a model from an :class:`FmuSpec`; :func:`write_ssp`: an SSP file from a system template.

Both runtimes of a model get one configuration (:func:`railtrack_config`), written as the Python
runtime's JSON and as the C header of the native runtime and of the Python runtime's shim, and one
kernel file (``kernel.bin``). The Python runtime vendors the railgreen modules it needs as a package
of their own (unique per build), keeping their relative imports.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import shutil
import string
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from xml.etree import ElementTree

from . import __version__, fmus
from .fmus.fmi.model_description import can_interpolate_inputs, fmi3_groups, model_description, model_description3
from .fmus.fmi.native import (FMI_DIR, PLATFORMS, PLUMBING, build_description, c_string, compile_library,
                              config_header, model_sources, platform_of)
from .fmus.fmi.quantities import QUANTITY_KERNEL_FILES
from .fmus.fmi.variables import Variable
from .contact import CONTRACT_INPUTS, CONTRACTS, read_roughness, read_wheel_roughness
from .contact_model import LONGEST_MAX_STEP, START_TOLERANCE, Table, defect_rows
from .defects import MAX_SWITCHES, SupportParameters
from .fmus.models.RailContact import variables as railcontact
from .fmus.models.RailTrack import variables as railtrack
from .fmus.models.Wheel import variables as wheel_vars
from .far_field import FarField
from .kernel import SLEEPER_QUANTITIES, GreenKernel, KernelSettings, observer_quantities
from .kernel_build import cached_kernel
from .streaming import METHODS
from .track import Defect, TrackParameters, default_track_path, read_defects, sleeper_positions
from .wheel import WheelParameters

PACKAGE = Path(__file__).resolve().parent  # railgreen/
FMUS = Path(fmus.__file__).resolve().parent  # railgreen/fmus/ (fmu_src/ in a checkout)
MODELS = FMUS / "models"
SYSTEMS = {"rail": ("RailTrack.fmu",), "one_wheel": ("RailTrack.fmu", "Wheel.fmu"),
           "bogie": ("RailTrack.fmu", "Wheel.fmu")}
RUNTIMES = ("python", "native")
DEFAULT_CACHE = Path(".cache") / "kernels"  # below the folder the build runs in
RAILTRACK_RUNTIME = ("kernel.py", "far_field.py", "streaming.py", "railtrack.py")  # railgreen modules the Python runtime vendors
WHEEL_RUNTIME = ("wheel.py",)  # the wheel needs no rail runtime
CONTACT_RUNTIME = (*RAILTRACK_RUNTIME, "wheel.py", "defects.py", "contact.py", "contact_model.py")


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of a model: name, variables, the railgreen modules its Python runtime needs, resources."""

    name: str  # model name ("RailTrack", "Wheel"): its folder in fmus/models/ and its slave class
    variables: list[Variable]
    description: str
    step: float  # default experiment step, s
    runtime_modules: tuple[str, ...]  # core modules the Python runtime vendors
    resources: dict[str, Path] = field(default_factory=dict)  # resources/ of both runtimes: name -> source file
    config: dict = field(default_factory=dict)  # the configuration: C header (RG_<KEY>) and the Python JSON
    config_file: str = ""  # resources/ file of the configuration for the Python runtime
    arrays: dict[str, tuple[float, ...]] = field(default_factory=dict)  # configuration arrays for C
    attributes: tuple[str, ...] = ()  # the model fields the variables refer to (default: as they come)
    state_check: tuple[str, str] = ("", "")  # (C file, expression) checking serialized states in the shim
    arrays3: dict[str, tuple[str, ...]] = field(default_factory=dict)  # FMI 3.0: size parameter -> its arrays
    macros: dict[str, str] = field(default_factory=dict)  # raw C definitions of the configuration header
    #: (resources/ file, hash) of each kernel the native runtime acquires, the model's own kernel first (RG_KERNEL_FILES)
    kernels: tuple[tuple[str, str], ...] = ()

    @property
    def folder(self) -> Path:
        return MODELS / self.name


def default_runtime() -> str:
    """"native" (compiled C: robust, fast, no Python in the host) where a C compiler exists, else "python"."""
    return "native" if shutil.which("cc") else "python"


def resolved_runtime(runtime: str | None) -> str:
    """The runtime asked for, or the default one (saying so on stderr when it falls back to Python)."""
    if runtime is None:
        runtime = default_runtime()
        if runtime == "python":
            print("no C compiler (cc) found: building the Python (pythonfmu) runtime instead of the native one; "
                  "install a C compiler (e.g. Debian's gcc) for the native runtime", file=sys.stderr)
    if runtime not in RUNTIMES:
        raise ValueError(f"--runtime must be one of {RUNTIMES}, got {runtime!r}")
    return runtime


def checked_target(runtime: str | None, platforms: tuple[str, ...], fmi: int) -> tuple[str, tuple[str, ...]]:
    """The runtime (:func:`resolved_runtime`) and the platforms (each once, their compilers found) of an FMU of FMI
    version fmi, checked before any kernel is built: the Python runtime is FMI 2.0 on linux64 only."""
    runtime = resolved_runtime(runtime)
    platforms = tuple(dict.fromkeys(platforms))
    if runtime == "python" and platforms != ("linux64",):
        raise ValueError(f"the Python runtime is built for linux64 only, not {', '.join(platforms)}: "
                         "use --runtime native")
    if fmi not in (2, 3) or (fmi == 3 and runtime == "python"):
        raise ValueError(f"--fmi must be 2 or 3 (3 with the native runtime only), got {fmi} with {runtime}")
    for platform in platforms:
        platform_of(platform)  # a missing compiler is named here
    return runtime, platforms


def guid_of(model_identifier: str) -> str:
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"railgreen:{model_identifier}")) + "}"


# ---- the RailTrack product ------------------------------------------------------------------------------
def checked_observer_quantities(names: tuple[str, ...], observers: tuple[float, ...]) -> tuple[str, ...]:
    """The observer quantities named (railgreen.kernel.observer_quantities), refused without observers."""
    quantities = observer_quantities(names)
    if quantities and not observers:
        raise ValueError(f"--observer-quantities {','.join(quantities)} needs --observers: there is no observer")
    return quantities


def railtrack_config(*, contacts: int, observers: tuple[float, ...], initial_positions: tuple[float, ...],
                     kernel: GreenKernel, method: str, sleepers: tuple[float, ...] = (),
                     sleeper_kernels: tuple[GreenKernel, ...] = (),
                     observer_kernels: dict[str, GreenKernel] | None = None) -> dict:
    """The one configuration of a RailTrack FMU (both runtimes read it: JSON or the generated C header);
    sleepers: positions (m, at (k + 1/2) d) read from sleeper_kernels (one per SLEEPER_QUANTITIES, in that order);
    observer_kernels: the kernel of each quantity the observers read besides w (OBSERVER_QUANTITIES' order);
    far_values: the float64 values of the far fields in a state (the rail's, then each sleeper quantity's, then each
    observer quantity's, as RailTrackModel writes them; 0 for the exact method)."""
    if method not in METHODS:
        raise ValueError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if sleepers and len(sleeper_kernels) != len(SLEEPER_QUANTITIES):
        raise ValueError(f"sleeper outputs need {len(SLEEPER_QUANTITIES)} kernels, got {len(sleeper_kernels)}")
    observer_kernels = observer_kernels or {}
    quantities = checked_observer_quantities(tuple(observer_kernels), observers)
    streams = ((*((k, len(sleepers)) for k in sleeper_kernels if sleepers),
                *((observer_kernels[q], len(observers)) for q in quantities)))
    far_values = far_field_values(kernel, contacts, contacts + len(observers), method, streams)
    return {"contacts": contacts, "observers": list(observers), "initial_positions": list(initial_positions),
            "kernel_hash": kernel.metadata["kernel_hash"], "n_lags": kernel.n_lags, "fast": int(method == "fast"),
            "far_values": far_values, "sleepers": list(sleepers),
            "sleeper_kernel_hashes": [k.metadata["kernel_hash"] for k in sleeper_kernels] if sleepers else [],
            "observer_quantities": list(quantities),
            "observer_kernel_hashes": [observer_kernels[q].metadata["kernel_hash"] for q in quantities]}


def railtrack_spec(*, config: dict, kernel_file: Path, step: float, description: str,
                   sleeper_kernel_files: tuple[Path, ...] = (), observer_kernel_files: tuple[Path, ...] = ()) -> FmuSpec:
    """What a RailTrack FMU is made of, for either runtime (sleeper_kernel_files, observer_kernel_files: the cached
    kernel files of config's sleeper_kernel_hashes and observer_kernel_hashes)."""
    variables = railtrack.railtrack_variables(config["contacts"], tuple(config["observers"]),
                                              tuple(config["initial_positions"]), tuple(config["sleepers"]),
                                              tuple(config["observer_quantities"]))
    quantities = (*(SLEEPER_QUANTITIES if config["sleepers"] else ()), *config["observer_quantities"])
    files = tuple(QUANTITY_KERNEL_FILES[q] for q in quantities)
    hashes = (*config["sleeper_kernel_hashes"], *config["observer_kernel_hashes"])
    return FmuSpec(
        name="RailTrack", variables=variables, description=description, step=step,
        runtime_modules=RAILTRACK_RUNTIME, attributes=railtrack.ATTRIBUTES,
        resources={railtrack.KERNEL_FILE: kernel_file,
                   **dict(zip(files, (*sleeper_kernel_files, *observer_kernel_files)))},
        config=config, config_file=railtrack.CONFIG_FILE, arrays3=railtrack.ARRAYS,
        arrays={"observer_positions": tuple(config["observers"]), "sleeper_positions": tuple(config["sleepers"])},
        state_check=("rail_state", "rg_state_check(bytes, size, RG_CONTACTS, RG_OBSERVERS, RG_SLEEPERS, RG_N_LAGS, "
                                   "RG_FAR_VALUES, RG_KERNEL_HASH, why, why_size)"),
        kernels=((railtrack.KERNEL_FILE, config["kernel_hash"]), *zip(files, hashes)))


def sleeper_note(sleepers: tuple[float, ...]) -> str:
    """The part of an FMU's description naming its sleeper outputs' positions (m), in the order of their elements
    (the FMI 3.0 arrays' descriptions point to it)."""
    return f"; sleeper outputs at x = {', '.join(f'{x:g}' for x in sleepers)} m" if sleepers else ""


#: configuration lists the C header does not carry as a size: their values are in arrays or the kernel table
_NOT_SIZES = ("initial_positions", "sleeper_kernel_hashes", "observer_kernel_hashes")


def _c_defines(spec: FmuSpec) -> dict[str, object]:
    """The C configuration of a spec: its config (sizes instead of lists) and the resource file names."""
    defines = {key: (len(value) if isinstance(value, list) else value) for key, value in spec.config.items()
               if key not in _NOT_SIZES}
    defines.update({f"{Path(name).stem}_file": name for name in spec.resources}, model_name=spec.name)
    return defines


def _kernel_macros(spec: FmuSpec) -> dict[str, str]:
    """The kernels the native runtime acquires (fmi/model_fmi2.c, model_fmi3.c): their count, resources/ files and hashes."""
    files, hashes = zip(*spec.kernels) if spec.kernels else ((), ())
    return {"RG_KERNEL_COUNT": str(len(spec.kernels)),
            "RG_KERNEL_FILES": "{" + ", ".join(map(c_string, files)) + "}",
            "RG_KERNEL_HASHES": "{" + ", ".join(map(c_string, hashes)) + "}"}


def build_railtrack_fmu(*, track_file: Path = default_track_path(), contacts: int = 1,
                        observers: tuple[float, ...] = (), out: Path = Path("dist") / "RailTrack.fmu",
                        settings: KernelSettings = KernelSettings(), cache_dir: Path = DEFAULT_CACHE,
                        initial_positions: tuple[float, ...] | None = None, progress: bool = True,
                        runtime: str | None = None, platforms: tuple[str, ...] = ("linux64",), fmi: int = 2,
                        method: str = "fast", sleepers: tuple[float, ...] = (),
                        observer_quantities: tuple[str, ...] = ()) -> dict:
    """Build and validate a RailTrack FMU; returns a summary (paths, sizes, accuracy, timings).

    sleepers: positions (m, at (k + 1/2) d; any other refused naming the nearest sleepers) whose rail-seat force
    Q_pad, ballast force Q_ballast and displacement z_sleeper are outputs, from a kernel of each quantity built
    (cached) with the same settings. observer_quantities: what the observers read besides w, some of "v", "a", "M"
    (outputs v_obs[k] m/s, a_obs[k] m/s2, M_obs[k] N m, after the sleepers'): each a kernel of its own (built and
    cached as the rail's: ~45 s, ~5 MB at the default settings) and a stream the step advances; each stream's values
    are evaluated only when one of its outputs is read.

    runtime: "native" (compiled C, needs no Python in the host; the default where a C compiler exists) or
    "python" (pythonfmu, numpy; the fallback). platforms: the binaries of the native runtime ("linux64",
    "win64": cross-compiled with mingw-w64); the Python runtime is linux64 only. fmi: 2 or 3 (FMI 3.0: the
    native runtime, arrays sized by structural parameters)."""
    if contacts < 1:
        raise ValueError(f"--contacts must be >= 1, got {contacts}")
    runtime, platforms = checked_target(runtime, tuple(platforms), fmi)
    quantities = checked_observer_quantities(tuple(observer_quantities), tuple(observers))
    started = time.perf_counter()
    track = TrackParameters.from_toml(track_file)
    if read_defects(track_file, track.d):
        raise ValueError(f"{track_file} has [[defect]] tables, which the RailTrack FMU does not carry (its loads are "
                         "prescribed and its steps re-shaped after the fact; a defective sleeper's force is solved with "
                         "the contacts at every kernel sample): build the RailContact FMU (railgreen build contact)")
    sleepers = sleeper_positions(tuple(sleepers), track.d)
    kernel, kernel_file = cached_kernel(track, settings, cache_dir, progress=progress)
    positions = tuple(initial_positions) if initial_positions else tuple(0.0 - 2.5 * i for i in range(contacts))  # 0.0, -2.5, ... (no -0.0)
    if len(positions) != contacts:
        raise ValueError(f"{len(positions)} initial positions for {contacts} contacts")
    sleeper_files = quantity_kernels(track, settings, cache_dir, progress) if sleepers else {}
    observer_files = quantity_kernels(track, settings, cache_dir, progress, quantities)
    config = railtrack_config(contacts=contacts, observers=tuple(observers), initial_positions=positions,
                              kernel=kernel, method=method, sleepers=sleepers,
                              sleeper_kernels=tuple(k for k, _ in sleeper_files.values()),
                              observer_kernels={q: k for q, (k, _) in observer_files.items()})
    accuracy = kernel.metadata["accuracy"]["max_error_over_peak"]
    spec = railtrack_spec(
        config=config, kernel_file=kernel_file, step=settings.dt,
        sleeper_kernel_files=tuple(path for _, path in sleeper_files.values()),
        observer_kernel_files=tuple(path for _, path in observer_files.values()),
        description=(f"Rail on discrete sleepers (track {track.content_hash()[:12]}), {contacts} contact(s); kernel "
                     f"dt {settings.dt} s, memory {settings.memory} s, range {settings.influence_range} m, band 0-"
                     f"{settings.f_max} Hz, interpolation error {accuracy:.1e} of peak, {method} method"
                     + sleeper_note(sleepers) + (f"; observers read {', '.join(quantities)}" if quantities else "")))
    tag = build_tag(spec, f"{runtime}-fmi{fmi}")
    if runtime == "native":
        model_identifier, problems = pack_native(spec=spec, tag=tag, out=Path(out), platforms=platforms, fmi=fmi)
    else:
        model_identifier, problems = pack_python(spec=spec, tag=tag, out=Path(out))
    return {"fmu": str(out), "bytes": Path(out).stat().st_size, "model_identifier": model_identifier,
            "runtime": runtime, "fmi": fmi, "platforms": list(platforms), "kernel_file": str(kernel_file),
            "kernel_accuracy": accuracy,
            "kernel_bytes": kernel.metadata["stored_bytes"], "kernel_build_seconds": kernel.metadata.get("build_seconds"),
            "peak_at_range": kernel.metadata["peak_at_range_over_peak"], "seconds": time.perf_counter() - started,
            "sleepers": list(sleepers), "observer_quantities": list(quantities), "problems": problems}


def build_contact_fmu(*, contract: str, track_file: Path = default_track_path(), contacts: int = 1,
                      out: Path = Path("dist") / "RailContact.fmu", settings: KernelSettings = KernelSettings(),
                      cache_dir: Path = DEFAULT_CACHE, initial_positions: tuple[float, ...] | None = None,
                      roughness: Path | None = None, progress: bool = True, runtime: str | None = None,
                      method: str = "fast", platforms: tuple[str, ...] = ("linux64",),
                      wheel_roughness: Path | None = None, sleepers: tuple[float, ...] = (), fmi: int = 2) -> dict:
    """Build and validate a RailContact FMU: the rail carrying the contacts of one contract (suspension, wheel,
    hertz; see railgreen.contact), optionally with a rail-fixed roughness table (CSV x,r in m, checked here) and a
    wheel-fixed profile (CSV s,r in m: s the rolled distance from 0 to the circumference, periodic; checked here;
    the FMU's wheel_profile[i], wheel_phase[i] say which wheels carry it where); sleepers: positions (m, at
    (k + 1/2) d) whose rail-seat force, ballast force and displacement are outputs (a kernel of each quantity is
    built and shipped). runtime: native (the default where a C compiler exists) or python, platforms and fmi (2 or 3:
    FMI 3.0, native runtime, the per-contact and per-sleeper variables arrays sized by n_contacts and n_sleepers) as
    for the RailTrack FMU. The summary's wheel_profile: its points and circumference (m), or None."""
    if contract not in CONTRACTS:
        raise ValueError(f"--contact must be one of {', '.join(CONTRACTS)}, got {contract!r}")
    if contacts < 1:
        raise ValueError(f"--contacts must be >= 1, got {contacts}")
    if method not in METHODS:
        raise ValueError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    runtime, platforms = checked_target(runtime, tuple(platforms), fmi)
    table = read_roughness(roughness) if roughness is not None else ((), ())  # a bad file fails before the kernel
    wheel_table = read_wheel_roughness(wheel_roughness) if wheel_roughness is not None else ((), ())
    started = time.perf_counter()
    track = TrackParameters.from_toml(track_file)
    sleepers = sleeper_positions(tuple(sleepers), track.d)
    kernel, kernel_file = cached_kernel(track, settings, cache_dir, progress=progress)
    positions = tuple(initial_positions) if initial_positions else tuple(0.0 - 2.5 * i for i in range(contacts))
    if len(positions) != contacts:
        raise ValueError(f"{len(positions)} initial positions for {contacts} contacts")
    sleeper_files = quantity_kernels(track, settings, cache_dir, progress) if sleepers else {}
    defects = support_rows(track, read_defects(track_file, track.d))
    wheel_profile = ({"points": len(wheel_table[0]), "circumference": wheel_table[0][-1]} if wheel_table[0] else None)
    spec = contact_spec(contract=contract, contacts=contacts, positions=positions, method=method, kernel=kernel,
                        kernel_file=kernel_file, table=table, roughness=roughness, wheel_table=wheel_table,
                        wheel_roughness=wheel_roughness, sleepers=sleepers, sleeper_files=sleeper_files,
                        defects=defects, description=(f"Rail on discrete sleepers (track {track.content_hash()[:12]}) carrying {contacts} "
                                     f"contact(s), contract {contract}; kernel dt {settings.dt} s, {method} method"
                                     + (f", roughness table of {len(table[0])} points" if table[0] else "")
                                     + (f", {len(defects) - 1} defective sleeper(s)" if defects else "")
                                     + (f", wheel profile of {wheel_profile['points']} points (circumference "
                                        f"{wheel_profile['circumference']:g} m)" if wheel_profile else "")
                                     + sleeper_note(sleepers)))
    tag = build_tag(spec, f"{runtime}-fmi{fmi}")
    if runtime == "native":
        model_identifier, problems = pack_native(spec=spec, tag=tag, out=Path(out), platforms=platforms, fmi=fmi)
    else:
        model_identifier, problems = pack_python(spec=spec, tag=tag, out=Path(out))
    return {"fmu": str(out), "bytes": Path(out).stat().st_size, "model_identifier": model_identifier,
            "runtime": runtime, "fmi": fmi, "platforms": list(platforms), "contract": contract, "kernel_file": str(kernel_file), "wheel_profile": wheel_profile,
            "seconds": time.perf_counter() - started, "problems": problems}


def support_rows(track: TrackParameters, defects: tuple[Defect, ...]) -> tuple[tuple[float, ...], ...]:
    """The defects' configuration rows (railgreen.contact_model.defect_rows): the intact vertical chain of the
    track's sleepers, then each defective sleeper's."""
    def chain(t: TrackParameters, gap: float | None = None) -> SupportParameters:
        return SupportParameters(t.k_rz, t.c_rz, t.M_s, t.k_bz, t.c_bz, gap)
    return defect_rows(chain(track), tuple((d.sleeper, chain(d.support(track), d.gap)) for d in defects))


def quantity_kernels(track: TrackParameters, settings: KernelSettings, cache_dir: Path, progress: bool,
                     quantities: tuple[str, ...] = SLEEPER_QUANTITIES) -> dict[str, tuple[GreenKernel, Path]]:
    """The kernel (and its cached file) of each quantity (default: the sleepers'), tabulated as the rail's
    (settings)."""
    return {quantity: cached_kernel(track, replace(settings, quantity=quantity), cache_dir, progress=progress)
            for quantity in quantities}


def far_field_values(kernel: GreenKernel, sources: int, receivers: int, method: str,
                     quantity_streams: tuple[tuple[GreenKernel, int], ...] = ()) -> int:
    """float64 values of the far fields in a state: the rail's (receivers: sources and observers) and each quantity
    stream's (its kernel and its receivers besides the sources); 0 for the exact method."""
    if method != "fast":
        return 0
    return FarField(kernel, sources, receivers).size() + sum(
        FarField(k, sources, sources + count).size() for k, count in quantity_streams)


def contact_spec(*, contract: str, contacts: int, positions: tuple[float, ...], method: str, kernel: GreenKernel,
                 kernel_file: Path, table: Table, roughness: Path | None, description: str,
                 wheel_table: Table = ((), ()), wheel_roughness: Path | None = None, sleepers: tuple[float, ...] = (),
                 sleeper_files: dict[str, tuple[GreenKernel, Path]] | None = None,
                 defects: tuple[tuple[float, ...], ...] = ()) -> FmuSpec:
    """What a RailContact FMU is made of, for either runtime: one configuration (JSON for Python, the generated
    header for C) with the roughness table and the wheel profile compiled into C and resource files for Python;
    with sleepers the sleeper quantities' kernels (sleeper_files: :func:`quantity_kernels`)."""
    inputs = CONTRACT_INPUTS[contract]
    sleeper_files = sleeper_files or {}
    sources = contacts + max(len(defects) - 1, 0)  # the defective sleepers' forces are the streams' sources too
    far_values = far_field_values(kernel, sources, sources, method,
                                  tuple((k, len(sleepers)) for k, _ in sleeper_files.values()))
    config = {"contract": contract, "contract_index": CONTRACTS.index(contract), "contacts": contacts,
              "initial_positions": list(positions), "method": method, "fast": int(method == "fast"),
              "far_values": far_values, "kernel_hash": kernel.metadata["kernel_hash"], "roughness_table": bool(table[0]),
              "roughness_points": len(table[0]), "wheel_table": bool(wheel_table[0]),
              "wheel_points": len(wheel_table[0]), "input_count": len(inputs),
              "parameter_count": len(railcontact.PARAMETERS), "signal_count": len(railcontact.ARRAYS),
              "longest_max_step": LONGEST_MAX_STEP, "start_tolerance": START_TOLERANCE, "n_lags": kernel.n_lags,
              "sleepers": list(sleepers), "defects": max(len(defects) - 1, 0),
              "defect_rows": [list(row) for row in defects], "max_switches": MAX_SWITCHES,
              "sleeper_kernel_hashes": [k.metadata["kernel_hash"] for k, _ in sleeper_files.values()]}
    resources = {railcontact.KERNEL_FILE: kernel_file,
                 **{QUANTITY_KERNEL_FILES[q]: path for q, (_, path) in sleeper_files.items()}}
    if roughness is not None:
        resources[railcontact.ROUGHNESS_FILE] = Path(roughness)
    if wheel_roughness is not None:
        resources[railcontact.WHEEL_ROUGHNESS_FILE] = Path(wheel_roughness)
    variables = railcontact.contact_variables(contract, contacts, positions, kernel.dt, wheel_table, sleepers)
    return FmuSpec(name="RailContact", variables=variables,
                   description=description, step=kernel.dt, runtime_modules=CONTACT_RUNTIME, resources=resources,
                   config=config, config_file=railcontact.CONFIG_FILE, attributes=railcontact.ATTRIBUTES,
                   arrays3=railcontact.FMI3_ARRAYS,
                   arrays={"roughness_x": table[0], "roughness_r": table[1], "wheel_s": wheel_table[0],
                           "wheel_r": wheel_table[1], "defect_table": tuple(v for row in defects for v in row) or (0.0,) * 7,
                           "sleeper_positions": tuple(sleepers),
                           "parameter_defaults": tuple(railcontact.PARAMETER_DEFAULTS.values())},
                   state_check=("contact_state", "rg_contact_state_check(bytes, size, RG_CONTRACT_INDEX, RG_CONTACTS, "
                                                 "RG_INPUT_COUNT, RG_PARAMETER_COUNT, RG_N_LAGS, RG_FAR_VALUES, "
                                                 "RG_DEFECTS, RG_KERNEL_HASH, why, why_size)"),
                   macros={"RG_CONTRACT_INPUTS": "{" + ", ".join(f"RG_ATTR_{name.upper()}" for name in inputs) + "}",
                           "RG_CONTRACT_NAME": c_string(contract)},
                   kernels=((railcontact.KERNEL_FILE, config["kernel_hash"]),
                            *((QUANTITY_KERNEL_FILES[q], k.metadata["kernel_hash"]) for q, (k, _) in sleeper_files.items())))


def build_wheel_fmu(*, out: Path = Path("dist") / "Wheel.fmu", step: float = KernelSettings().dt,
                    wheel: WheelParameters = WheelParameters()) -> dict:
    """Build and validate the reference Wheel FMU (Hertz contact, implicit or naive coupling); Python runtime.
    step: the communication step (time_step's start, s); wheel: the parameters' start values."""
    config = {**asdict(wheel), "time_step": float(step)}
    spec = FmuSpec(name="Wheel", variables=wheel_vars.wheel_variables(step, wheel), step=step,
                   description="Rigid unsprung wheel mass on the rail through a nonlinear Hertz contact (railgreen)",
                   runtime_modules=WHEEL_RUNTIME, config=config, config_file=wheel_vars.CONFIG_FILE)
    model_identifier, problems = pack_python(spec=spec, tag=build_tag(spec, "python"), out=Path(out))
    return {"fmu": str(out), "bytes": Path(out).stat().st_size, "model_identifier": model_identifier,
            "problems": problems}


def build_coupled_system(*, system: str, out: Path, wheel: WheelParameters = WheelParameters(),
                         wheelbase: float = 2.5, implicit: bool = True, cross_coupling: bool = True,
                         track_file: Path = default_track_path(), settings: KernelSettings = KernelSettings(),
                         cache_dir: Path = DEFAULT_CACHE, progress: bool = True, runtime: str | None = None) -> dict:
    """RailTrack + Wheel FMUs and the one_wheel or bogie SSP (components rail, wheel1[, wheel2])."""
    if wheelbase <= 0:
        raise ValueError(f"--wheelbase must be > 0 m, got {wheelbase}")
    n = 1 if system == "one_wheel" else 2
    out = Path(out)
    rail = build_railtrack_fmu(track_file=track_file, contacts=n, out=out.with_name(out.stem + "_RailTrack.fmu"),
                               settings=settings, cache_dir=cache_dir, progress=progress, runtime=runtime,
                               initial_positions=(wheel.x0, wheel.x0 - wheelbase)[:n])
    wheel_fmu = build_wheel_fmu(out=out.with_name(out.stem + "_Wheel.fmu"), step=settings.dt, wheel=wheel)
    fields = {name.upper(): repr(float(getattr(wheel, name))) for name, *_ in wheel_vars.WHEEL_PARAMETERS}
    fields.update(X0_REAR=repr(float(wheel.x0 - wheelbase)), IMPLICIT=str(implicit).lower(),
                  CROSS_COUPLING=str(cross_coupling).lower())
    for i in (1, 2):  # the naive wheel reads the rail's w; the implicit one does not need it
        fields[f"W_CONNECTION_{i}"] = "" if implicit else (
            f'      <ssd:Connection startElement="rail" startConnector="w[{i}]" endElement="wheel{i}" endConnector="w"/>')
    ssp = write_ssp(system=system, out=out, fmus={"RailTrack.fmu": Path(rail["fmu"]), "Wheel.fmu": Path(wheel_fmu["fmu"])},
                    fields=fields)
    return {"ssp": str(ssp), "rail": rail, "wheel": wheel_fmu, "problems": rail["problems"] + wheel_fmu["problems"]}


# ---- packing ----------------------------------------------------------------------------------------------
def build_tag(spec: FmuSpec, runtime: str) -> str:
    """A short hash of everything that makes this FMU what it is: its identifier's suffix."""
    digest = hashlib.sha256(json.dumps([spec.name, [v.name for v in spec.variables], spec.config, spec.description,
                                        __version__, runtime]).encode())
    for source in sorted({*model_sources(spec.folder, 2), *model_sources(spec.folder, 3), FMI_DIR / "status_shim.c",
                          spec.folder / "slave.py"}):
        digest.update(source.read_bytes())
    return digest.hexdigest()[:10]


def _write_config_header(spec: FmuSpec, folder: Path, guid: str, extra: dict[str, object] | None = None,
                         macros: dict[str, str] | None = None, includes: tuple[str, ...] = (),
                         groups: list | None = None) -> Path:
    path = folder / f"{spec.name.lower()}_config.h"
    attributes = spec.attributes or tuple(dict.fromkeys(v.attribute for v in spec.variables))
    path.write_text(config_header(name=spec.name, variables=spec.variables, attributes=attributes,
                                  defines={"guid": guid, **_c_defines(spec), **(extra or {})}, arrays=spec.arrays,
                                  macros={**_kernel_macros(spec), **spec.macros, **(macros or {})}, includes=includes,
                                  groups=groups))
    return path


def pack_native(*, spec: FmuSpec, tag: str, out: Path, platforms: tuple[str, ...] = ("linux64",),
                fmi: int = 2) -> tuple[str, list[str]]:
    """The FMU with the native C runtime: sources/ (with the generated configuration and a
    buildDescription.xml: they compile on their own), the compiled library of each platform
    (binaries/linux64/<id>.so, binaries/win64/<id>.dll; FMI 3.0: x86_64-linux, x86_64-windows), the
    resources; no Python is needed to run it. fmi: 2 or 3 (the FMI layer over the same model).
    Returns (identifier, problems)."""
    model_identifier, guid = f"{spec.name}_{tag}", guid_of(f"{spec.name}_{tag}")
    groups = fmi3_groups(spec.variables, spec.arrays3) if fmi == 3 else None
    targets = [platform_of(name) for name in dict.fromkeys(platforms)]
    if not targets:
        raise ValueError(f"no platform to build for: choose from {', '.join(PLATFORMS)}")
    with tempfile.TemporaryDirectory(prefix="railgreen_native_") as tmp:
        sources = Path(tmp) / "sources"
        sources.mkdir()
        for source in model_sources(spec.folder, fmi):
            shutil.copy2(source, sources / source.name)
        _write_config_header(spec, sources, guid, groups=groups)
        source_files = sorted(p.name for p in sources.glob("*.c"))
        (sources / "buildDescription.xml").write_text(build_description(model_identifier=model_identifier,
                                                                        source_files=source_files))
        files = {}
        for target in targets:
            library = Path(tmp) / target.name / f"{model_identifier}{target.suffix}"  # a DLL's name is its own
            library.parent.mkdir()
            compile_library(sources, library, platform=target.name)
            files[f"binaries/{target.name if fmi == 2 else target.fmi3_name}/{library.name}"] = library
        if fmi == 3:
            xml = model_description3(groups=groups, model_name=spec.name, model_identifier=model_identifier,
                                     token=guid, step=spec.step, description=spec.description)
        else:
            xml = model_description(variables=spec.variables, model_name=spec.name, model_identifier=model_identifier,
                                    guid=guid, step=spec.step, description=spec.description, tool="native C runtime",
                                    source_files=tuple(source_files))
        files.update({f"sources/{p.name}": p for p in sorted(sources.iterdir())})
        files.update({f"resources/{name}": source for name, source in spec.resources.items()})  # config: compiled in
        _zip(out, xml, files)
    return model_identifier, _validate(out)


def pack_python(*, spec: FmuSpec, tag: str, out: Path) -> tuple[str, list[str]]:
    """The FMU with the Python runtime (pythonfmu): the slave module, the vendored railgreen package and the
    resources, pythonfmu's library behind railgreen's shim. Returns (identifier, problems)."""
    model_identifier, guid = f"{spec.name}_{tag}", guid_of(f"{spec.name}_{tag}")
    package, module = f"rgrt_{tag}", f"{spec.name.lower()}_{tag}"
    with tempfile.TemporaryDirectory(prefix="railgreen_fmu_") as tmp:
        staging = Path(tmp) / "stage"
        staging.mkdir()
        _vendor(staging / package, spec)
        script = staging / f"{module}.py"
        script.write_text(entry_module(spec.name, package))
        resources = [shutil.copy2(source, staging / name) for name, source in spec.resources.items()]
        if spec.config_file:
            resources.append(staging / spec.config_file)
            resources[-1].write_text(json.dumps(spec.config, indent=2))
        built = Path(tmp) / f"{model_identifier}.fmu"
        _pythonfmu_build(script, built, [staging / package, *map(Path, resources)])
        check_value_references(built, spec.variables)
        shim = _compile_shim(spec, Path(tmp), guid, inner=f"{model_identifier}_python.so", module=module)
        xml = model_description(variables=spec.variables, model_name=spec.name, model_identifier=model_identifier,
                                guid=guid, step=spec.step, description=spec.description,
                                tool=f"pythonfmu {importlib.metadata.version('pythonfmu')}")
        with tempfile.TemporaryDirectory(prefix="railgreen_unpack_") as unpack:
            with zipfile.ZipFile(built) as src:
                src.extractall(unpack)
            root = Path(unpack)
            inner = root / "binaries" / "linux64" / f"{module}.so"
            if not inner.exists():
                inner = next((root / "binaries" / "linux64").glob("*.so"))
            files = {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()
                     and p.name != "modelDescription.xml" and "binaries" not in p.relative_to(root).parts}
            files[f"binaries/linux64/{model_identifier}_python.so"] = inner  # win64 is left out: built and tested on linux64 only
            files[f"binaries/linux64/{model_identifier}.so"] = shim
            _zip(out, xml, files)
    return model_identifier, _validate(out)


def _pythonfmu_build(script: Path, dest: Path, project_files: list[Path]) -> None:
    """pythonfmu's builder in a process of its own: in this one, ``import pythonfmu`` may find the copy that a
    Python-runtime FMU opened here earlier put on sys.path (its resources/pythonfmu, without the builder's
    binaries), not the installed package."""
    command = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest), *map(str, project_files)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 or not dest.is_file():
        raise RuntimeError(f"pythonfmu could not build {dest.name}: {(done.stderr or done.stdout).strip()[-2000:]}")


def entry_module(model: str, package: str) -> str:
    """The module pythonfmu loads: the slave class of the vendored runtime, and a fix for pythonfmu 0.7.0.

    pythonfmu's fmi2Instantiate (findClass) runs this source again in the module's namespace and then
    releases a reference to that namespace it never took (a Py_DECREF of the borrowed PyModule_GetDict):
    unmended, the namespace of a module this small is freed inside the first instantiation (seen as
    <module '?'> and crashes). The first statement gives that reference each time findClass runs it."""
    return (f'"""Entry module of the {model} FMU for pythonfmu: the slave class of the vendored railgreen runtime.\n\n'
            f"pythonfmu 0.7.0 runs this source at each fmi2Instantiate and then drops a reference to this namespace\n"
            f'that it never took; the first statement gives it one (see railgreen.build.entry_module)."""\n\n'
            f"import ctypes\n\nctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))\n\n"
            f"from {package}.fmus.models.{model}.slave import {model}  # noqa: E402\n\n__all__ = [\"{model}\"]\n")


def check_value_references(fmu: Path, variables: list[Variable]) -> None:
    """Assert the contract with pythonfmu: it numbers the registered variables in registration order, which
    must be the positions in our list (our model description and the shim's table use them)."""
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    theirs = {v.get("name"): int(v.get("valueReference")) for v in root.iter("ScalarVariable")}
    ours = {v.name: vr for vr, v in enumerate(variables)}
    if theirs != ours:
        differing = sorted(name for name in ours.keys() | theirs.keys() if ours.get(name) != theirs.get(name))
        raise RuntimeError(f"pythonfmu numbers the variables differently from railgreen's list: {differing[:5]}")


def _vendor(package: Path, spec: FmuSpec) -> None:
    """The railgreen modules the slave needs, under package/ with railgreen's own tree (relative imports hold)."""
    files: dict[str, Path | None] = {name: PACKAGE / name for name in spec.runtime_modules}
    for sub in ("", "fmus/", "fmus/fmi/", "fmus/models/", f"fmus/models/{spec.name}/"):
        files[f"{sub}__init__.py"] = None  # plain markers: railgreen's own __init__ imports the physics (scipy)
    files.update({"fmus/fmi/adapter.py": FMUS / "fmi" / "adapter.py", "fmus/fmi/variables.py": FMUS / "fmi" / "variables.py",
                  "fmus/fmi/quantities.py": FMUS / "fmi" / "quantities.py",
                  "fmus/fmi/model_slave.py": FMUS / "fmi" / "model_slave.py",
                  f"fmus/models/{spec.name}/variables.py": spec.folder / "variables.py",
                  f"fmus/models/{spec.name}/slave.py": spec.folder / "slave.py"})
    for name, source in files.items():
        target = package / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(source.read_text() if source else f'"""railgreen runtime vendored into one {spec.name} FMU."""\n')


def _compile_shim(spec: FmuSpec, tmp: Path, guid: str, *, inner: str, module: str) -> Path:
    """The Python runtime's binary: fmi/status_shim.c, the generic plumbing and the model's state check."""
    sources = tmp / "shim"
    sources.mkdir()
    check_file, check = spec.state_check
    for source in (FMI_DIR / "status_shim.c", *PLUMBING,
                   *((spec.folder / "native" / f"{check_file}.c", spec.folder / "native" / f"{check_file}.h")
                     if check_file else ())):
        shutil.copy2(source, sources / source.name)
    header = _write_config_header(spec, sources, guid, {"slave_module": module,
                                                        "can_interpolate_inputs": can_interpolate_inputs(spec.name)},
                                  macros={"RG_STATE_CHECK(bytes, size, why, why_size)": check} if check else None,
                                  includes=(f"{check_file}.h",) if check_file else ())
    shim = tmp / "shim.so"
    compile_library(sources, shim, extra=(f"-DINNER_LIBRARY={c_string(inner)}", f'-DMODEL_CONFIG="{header.name}"'))
    return shim


def _zip(out: Path, model_description_xml: bytes, files: dict[str, Path]) -> None:
    """Write the FMU archive atomically (a failed build leaves no half-written file)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
        fmu.writestr("modelDescription.xml", model_description_xml)
        for name, source in files.items():
            fmu.write(source, name)
    partial.replace(out)


def _validate(fmu: Path) -> list[str]:
    from fmpy.validation import validate_fmu

    return validate_fmu(str(fmu))


def write_ssp(*, system: str, out: Path, fmus: dict[str, Path], fields: dict[str, str] | None = None) -> Path:
    """Pack the system template fmus/systems/<system>.ssd (its ${...} fields filled in) with the FMUs it names."""
    needed = SYSTEMS[system]
    missing = set(needed) - set(fmus)
    if missing:
        raise ValueError(f"system {system!r} needs FMUs {sorted(missing)}")
    text = string.Template((FMUS / "systems" / f"{system}.ssd").read_text()).substitute(fields or {})
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr("SystemStructure.ssd", text)
        for name in needed:
            ssp.write(fmus[name], f"resources/{name}")
    partial.replace(out)
    return out


__all__ = ["FmuSpec", "RUNTIMES", "SYSTEMS", "build_contact_fmu", "build_coupled_system", "build_railtrack_fmu", "build_wheel_fmu",
           "check_value_references", "default_runtime", "pack_native", "pack_python", "railtrack_config",
           "write_ssp"]
