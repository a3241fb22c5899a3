"""Build the three example vehicle FMUs (pythonfmu, FMI 2.0 co-simulation) and validate them with fmpy.

    python examples/vehicles/build_vehicles.py [--out dist/vehicles]

``build_vehicle_fmus(out_dir)`` returns {model name: path of the built .fmu}. Each FMU vendors the
shared equations (half_bogie.py) and plumbing (half_bogie_fmu.py) beside its entry module.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ENTRY_MODULES = {"HalfBogieFrame": "half_bogie_frame", "SprungHalfBogie": "sprung_half_bogie",
                 "HalfBogieWithWheels": "half_bogie_with_wheels"}
SHARED = ("half_bogie", "half_bogie_fmu")
OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}


def build_vehicle_fmus(out_dir: Path) -> dict[str, Path]:
    """Build HalfBogieFrame.fmu, SprungHalfBogie.fmu and HalfBogieWithWheels.fmu into out_dir.

    Raises RuntimeError if fmpy's validate_fmu finds a problem in one of them."""
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path_before = list(sys.path)
    built: dict[str, Path] = {}
    try:
        for model, module in ENTRY_MODULES.items():
            fmu = Path(FmuBuilder.build_FMU(HERE / f"{module}.py", dest=out_dir / f"{model}.fmu",
                                            project_files=[HERE / f"{name}.py" for name in SHARED], **OPTIONS))
            problems = validate_fmu(str(fmu))
            if problems:
                raise RuntimeError(f"{fmu} is not valid: " + "; ".join(problems))
            built[model] = fmu
    finally:
        # pythonfmu imports the scripts to read their classes and leaves them (and their folder on sys.path)
        # behind: an FMU later loaded in this process would then run these sources, not its vendored copies
        for module in (*ENTRY_MODULES.values(), *SHARED):
            sys.modules.pop(module, None)
        sys.path[:] = path_before
    return built


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE.parents[1] / "dist" / "vehicles", help="output folder")
    args = parser.parse_args(argv)
    for model, fmu in build_vehicle_fmus(args.out).items():
        print(f"{model}: {fmu}")


if __name__ == "__main__":
    main()
