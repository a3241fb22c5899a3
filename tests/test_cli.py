"""The railgreen command (railgreen.cli) and its alias build_fmu.py: helps that state units and defaults, one-line
errors with exit status 2, and coarse FMUs built, described (info) and validated through the command line."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from railgreen.cli import main
from railgreen.contact import ContactParameters
from railgreen.kernel import KernelSettings, read_metadata

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / ".cache" / "kernels"
COARSE = ("--dt", "1e-4", "--cache-dir", str(CACHE))  # a kernel of seconds, shared with the other tests


def railgreen(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The command in a child process, as a user runs it (python -m railgreen: the console script's main)."""
    return subprocess.run([sys.executable, "-m", "railgreen", *map(str, args)], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


def help_text(capsys: pytest.CaptureFixture, *args: str) -> str:
    with pytest.raises(SystemExit) as exit_status:
        main([*args, "--help"])
    assert exit_status.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines: compare words


def test_console_script_is_installed() -> None:
    script = shutil.which("railgreen", path=str(Path(sys.executable).parent))
    assert script is not None, "pip install -e . installs the railgreen script beside the interpreter"
    result = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0
    assert all(command in result.stdout for command in ("build", "reproduce", "info", "validate"))


def test_kernel_help_shows_the_defaults_of_kernel_settings(capsys: pytest.CaptureFixture) -> None:
    defaults = KernelSettings()
    for product in (("railtrack",), ("contact",), ("system", "bogie"), ("system", "vehicle_hertz")):
        text = help_text(capsys, "build", *product)
        assert f"Hz (default {defaults.f_max})" in text  # the band follows KernelSettings().f_max
        assert f"s: communication steps are whole multiples of it (default {defaults.dt})" in text
        assert f"influence range, m:" in text and f"(default {defaults.influence_range})" in text
        assert f"kernel memory, s: the tabulated lags (default {defaults.memory})" in text


@pytest.mark.parametrize("product, present, absent", [
    (("railtrack",), ["--observers X,...", "--fmi", "--system {rail}", "(default dist/RailTrack.fmu)"],
     ["--contract", "--roughness", "--wheelbase"]),
    (("contact",), ["--contract", "(required)", "--roughness FILE.csv", "header x,r (m;", "--fmi",
                    "(default dist/RailContact.fmu)"], ["--observers", "--wheelbase"]),
    (("wheel",), ["communication step the master uses (the rail kernel's dt), s (default", "(default dist/Wheel.fmu)"],
     ["--track", "--f-max", "--contacts"]),
    (("system", "bogie"), ["--wheelbase M", "bogie wheelbase, m (bogie only) (default 2.5)", "--naive",
                           "wheel unsprung mass of the wheel, kg (default 600.0)", "(default dist/bogie.ssp)"],
     ["--contract", "--observers", "--platforms"]),
    (("system", "vehicle_suspension"), ["the vehicle's speed, m/s", "(default 40.0)", "--roughness FILE.csv",
                                        "(default dist/vehicle_suspension.ssp)"],
     ["--wheelbase", "--mass", "--observers"]),
])
def test_each_product_has_its_own_options(capsys: pytest.CaptureFixture, product: tuple[str, ...],
                                          present: list[str], absent: list[str]) -> None:
    text = help_text(capsys, "build", *product)
    assert [p for p in present if p not in text] == []
    assert [a for a in absent if a in text] == []


def test_other_commands_state_their_defaults(capsys: pytest.CaptureFixture) -> None:
    assert "output folder (default results)" in help_text(capsys, "reproduce")
    assert "(default: the paper's track," in help_text(capsys, "reproduce")
    assert "steps of the default experiment's step size to simulate (default 10)" in help_text(capsys, "validate")
    assert "the FMU file (.fmu)" in help_text(capsys, "info")


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bad")
    (folder / "rough.csv").write_text("x,r\n0.0,0.0\n0.1,abc\n")
    (folder / "text.fmu").write_text("not a zip archive")
    with zipfile.ZipFile(folder / "empty.fmu", "w") as archive:
        archive.writestr("resources/readme.txt", "no model description")
    return {"folder": folder, "rough": folder / "rough.csv", "text": folder / "text.fmu", "empty": folder / "empty.fmu"}


@pytest.mark.parametrize("args, reason", [
    (("build", "railtrack", "--dt", "-1"), "kernel setting dt must be a positive number, got -1.0"),
    (("build", "railtrack", "--contacts", "0", *COARSE), "--contacts must be >= 1, got 0"),
    (("build", "railtrack", "--f-max", "0", *COARSE), "kernel setting f_max must be a positive number"),
    (("build", "railtrack", "--track", "{folder}/missing.toml", *COARSE), "track file not found"),
    (("build", "contact", "--contract", "wheel", "--roughness", "{rough}", *COARSE), "line 3: expected two numbers"),
    (("build", "contact", *COARSE), "the following arguments are required: --contract"),
    (("build", "railtrack", "--dt", "abc"), "argument --dt: invalid float value: 'abc'"),
    (("build", "railtrack", "--observers", "0,x"), "expected comma-separated numbers, got '0,x'"),
    (("info", "{text}"), "not an FMU (not a zip archive)"),
    (("info", "{empty}"), "not an FMU (no modelDescription.xml)"),
    (("info", "{folder}/missing.fmu"), "cannot be read (No such file or directory)"),
    (("validate", "{text}"), "not an FMU (not a zip archive)"),
    (("reproduce", "--track", "{folder}/missing.toml", "--out", "{folder}/paper"), "track file not found"),
])
def test_a_bad_value_is_one_line_and_exit_2(bad_files: dict[str, Path], args: tuple[str, ...], reason: str) -> None:
    result = railgreen(*(arg.format(**bad_files) for arg in args))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.splitlines()) == 1, result.stderr
    assert reason in result.stderr and result.stderr.startswith("railgreen")


def test_the_alias_reports_bad_values_alike() -> None:
    result = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--contacts", "0", *COARSE],
                            capture_output=True, text=True, timeout=300)
    assert (result.returncode, result.stderr) == (2, "build_fmu.py: error: --contacts must be >= 1, got 0\n")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A RailTrack FMU (1 contact, 1 observer), a RailContact FMU (suspension, 2 contacts), both native and coarse,
    and the RailTrack FMU again through build_fmu.py."""
    folder = tmp_path_factory.mktemp("cli")
    rail = railgreen("build", "railtrack", "--observers", "0", *COARSE, "--out", folder / "RailTrack.fmu",
                     "--runtime", "native")
    contact = railgreen("build", "contact", "--contract", "suspension", "--contacts", "2", *COARSE,
                        "--out", folder / "RailContact.fmu", "--runtime", "native")
    alias = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--observers", "0", *COARSE, "--runtime",
                            "native", "--out", str(folder / "alias" / "RailTrack.fmu")],
                           capture_output=True, text=True, timeout=600)
    return {"folder": folder, "rail": rail, "contact": contact, "alias": alias}


def test_build_prints_what_it_built_the_band_and_the_accuracy(built: dict) -> None:
    assert built["rail"].returncode == 0, built["rail"].stderr
    out = built["rail"].stdout
    metadata = read_metadata((zipfile.ZipFile(built["folder"] / "RailTrack.fmu").read("resources/kernel.bin")))
    assert f"built {built['folder'] / 'RailTrack.fmu'}" in out and "RailTrack, FMI 2.0, native runtime" in out
    assert f"band 0-{KernelSettings().f_max:g} Hz" in out and "dt 0.0001 s" in out
    assert f"interpolation error {metadata['accuracy']['max_error_over_peak']:.2e} of the kernel peak" in out
    assert "fmpy validate: no problems" in out


def test_contact_build_prints_the_static_forces(built: dict) -> None:
    assert built["contact"].returncode == 0, built["contact"].stderr
    static = ContactParameters()
    assert (f"static suspension force S0 = {static.static_load:g} N (static_load); static contact force "
            f"F0 = S0 + m g = {static.static_force:g} N") in built["contact"].stdout


def test_info_of_a_railtrack_fmu(built: dict) -> None:
    result = railgreen("info", built["folder"] / "RailTrack.fmu")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "RailTrack, FMI 2.0 co-simulation" in lines[0] and lines[1].startswith("  native runtime for linux64")
    assert f"  band 0-{KernelSettings().f_max:g} Hz (df 1 Hz); dt 0.0001 s, memory 0.1 s" in result.stdout
    assert "measured accuracy: interpolation error" in result.stdout and "far-field fit" in result.stdout
    rows = {line.split()[0]: line.split()[1:4] for line in lines if line.startswith("  ") and len(line.split()) > 3}
    assert rows["F[1]"] == ["input", "Real", "N"]
    assert rows["w[1]"] == ["output", "Real", "m"] and rows["w_obs[1]"] == ["output", "Real", "m"]
    assert rows["C0[1]"] == ["output", "Real", "m/N"] and rows["x_obs[1]"] == ["parameter", "Real", "m"]
    assert "contract" not in result.stdout


def test_info_of_a_railcontact_fmu_states_contract_and_static_forces(built: dict) -> None:
    result = railgreen("info", built["folder"] / "RailContact.fmu")
    assert result.returncode == 0, result.stderr
    static = ContactParameters()
    assert "\ncontract suspension:\n" in result.stdout
    assert f"S0 = {static.static_load:g} N" in result.stdout and f"F0 = S0 + m g = {static.static_force:g} N" in result.stdout
    rows = {line.split()[0]: line.split()[1:4] for line in result.stdout.splitlines() if line.startswith("  ")}
    assert rows["za[2]"] == ["input", "Real", "m"] and rows["S_apply[1]"] == ["output", "Real", "N"]


def test_info_refuses_an_fmu_of_another_tool(built: dict) -> None:
    foreign = built["folder"] / "foreign.fmu"
    with zipfile.ZipFile(built["folder"] / "RailTrack.fmu") as source, zipfile.ZipFile(foreign, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'generationTool="railgreen', b'generationTool="another tool')
            target.writestr(item, data)
    result = railgreen("info", foreign)
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1
    assert "an FMU, but not a railgreen one ('RailTrack', generated by another tool" in result.stderr


def test_validate_passes_on_the_built_fmus(built: dict) -> None:
    for name in ("RailTrack.fmu", "RailContact.fmu"):
        result = railgreen("validate", built["folder"] / name)
        assert result.returncode == 0, result.stdout + result.stderr
        assert "fmpy validate_fmu: 0 problem(s)" in result.stdout
        assert "simulate_fmu: 10 steps of 0.0001 s from t = 0 s" in result.stdout


def test_validate_fails_on_a_broken_fmu(built: dict) -> None:
    broken = built["folder"] / "broken.fmu"
    with zipfile.ZipFile(built["folder"] / "RailTrack.fmu") as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="w_obs[1]"', b'name="w[1]"')  # two variables of one name
            target.writestr(item, data)
    result = railgreen("validate", broken)
    assert result.returncode == 1
    assert "PROBLEM:" in result.stdout and "w[1]" in result.stdout


def test_the_alias_builds_the_same_fmu(built: dict) -> None:
    assert built["alias"].returncode == 0, built["alias"].stderr
    ours = read_md(built["folder"] / "RailTrack.fmu")
    alias = read_md(built["folder"] / "alias" / "RailTrack.fmu")
    assert alias == ours  # the identifier hashes the variables, configuration, description and sources


def read_md(fmu: Path) -> tuple[str, list[tuple[str, str]]]:
    md = read_model_description(fmu)
    return md.coSimulation.modelIdentifier, [(v.name, v.causality) for v in md.modelVariables]


def test_wheel_fmu_starts_at_the_options_and_runs_its_default_experiment(tmp_path: Path) -> None:
    """The Wheel FMU's parameters and time_step start where the options put them, in the model description and in
    the model: a step of --dt is not refused by a time_step left at another value."""
    fmu = tmp_path / "Wheel.fmu"
    assert railgreen("build", "wheel", "--dt", "1e-4", "--mass", "500", "--out", fmu).returncode == 0
    starts = {v.name: v.start for v in read_model_description(fmu).modelVariables}
    assert (starts["mass"], starts["time_step"], starts["static_load"]) == ("500.0", "0.0001", "60000.0")
    result = railgreen("validate", fmu)
    assert result.returncode == 0, result.stdout
    assert "simulate_fmu: 10 steps of 0.0001 s" in result.stdout


def read_model_description(fmu: Path):
    from fmpy import read_model_description as read

    return read(str(fmu))
