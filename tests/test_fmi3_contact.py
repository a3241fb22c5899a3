"""The FMI 3.0 RailContact FMU (native runtime, `railgreen build contact --fmi 3`): the same C model as the FMI 2.0
FMU behind the one FMI 3.0 layer of every native model (fmi/model_fmi3.c over contact_model.c): the per-contact
inputs and outputs arrays sized by n_contacts, Q_pad, Q_ballast, z_sleeper by n_sleepers, the parameters scalars.
Over a defective track (a hanging sleeper among the sleeper outputs; the suspension contract's wheels with a flat, a
Boolean array wheel_profile set): valid for fmpy, outputs equal to the FMI 2.0 FMU's, states replayed, refusals as
fmi3Error with their reasons logged."""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmu_runner import run
from test_sleepers import CACHE, COARSE, EQUAL, sleeper_outputs, sleepers_at
from test_wheel_profile import flat_profile, write_table

from railgreen.build import build_contact_fmu
from railgreen.cli import main
from railgreen.contact import CONTRACT_INPUTS, CONTRACT_OUTPUTS
from railgreen.kernel import SLEEPER_QUANTITIES
from railgreen.track import TrackParameters, default_track_path

CONTACTS = 2
#: sleeper k = 1 hangs 0.3 mm above its ballast: it lands as the first contact passes (hanging 1 mm it would not: its
#: z_sleeper then peaks near 0.46 mm); the sleeper outputs are k = 0 and 1
HANGING = """
[[defect]]
sleeper = "1.047 m"
gap = "0.3 mm"
"""
STEP = 1e-3  # s: 10 kernel samples
STEPS = 20  # per run: the first contact from 0 to 0.8 m at 40 m/s, then on to 1.6 m (continued): over both sleepers
FMI3_ERROR = 3
#: the suspension contract's FMUs carry a wheel flat, on both wheels (wheel_profile's start: the first only)
FLAT_ON_BOTH = {"suspension": [True, True]}


def fmi2_outputs(contract: str) -> list[str]:
    """The FMI 2.0 names of a contract's outputs, in the FMI 3.0 arrays' element order."""
    return [f"{name}[{i + 1}]" for name in CONTRACT_OUTPUTS[contract] for i in range(CONTACTS)] + sleeper_outputs(2)


@pytest.fixture(scope="module", params=("hertz", "suspension", "wheel"))
def built(request: pytest.FixtureRequest, track: TrackParameters, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One contract's FMI 2.0 and FMI 3.0 FMUs over the hanging sleeper: the contract, the summaries and the runs
    (FMI 2.0: 2 STEPS; FMI 3.0: fmi3_profile_run's)."""
    contract = request.param
    tmp = tmp_path_factory.mktemp(f"fmi3_{contract}")
    track_file = tmp / "hanging.toml"
    track_file.write_text(default_track_path().read_text(encoding="utf-8") + HANGING, encoding="utf-8")
    flat = FLAT_ON_BOTH.get(contract)
    wheel = write_table(tmp / "flat.csv", flat_profile(), "s,r") if flat else None
    summaries = {fmi: build_contact_fmu(contract=contract, track_file=track_file, contacts=CONTACTS,
                                        sleepers=sleepers_at(track, 0, 1), out=tmp / f"RailContact{fmi}.fmu",
                                        settings=COARSE, cache_dir=CACHE, progress=False, runtime="native", fmi=fmi,
                                        wheel_roughness=wheel)
                 for fmi in (2, 3)}
    outputs = fmi2_outputs(contract)
    two = run("profile_run", module="contact_runner", fmu=summaries[2]["fmu"], h=STEP, steps=2 * STEPS,
              contacts=CONTACTS, outputs=outputs,
              start={f"wheel_profile[{i + 1}]": on for i, on in enumerate(flat)} if flat else None)
    three = run("fmi3_profile_run", module="contact_runner", fmu=summaries[3]["fmu"], h=STEP, steps=STEPS,
                contacts=CONTACTS, arrays=[*CONTRACT_OUTPUTS[contract], *SLEEPER_QUANTITIES], values=len(outputs),
                flags={"wheel_profile": flat} if flat else None)
    return {"contract": contract, "summaries": summaries, "fmi2": np.array(two["outputs"]), "fmi3": three}


def test_fmi3_contact_fmu_is_valid_and_declares_arrays(built: dict) -> None:
    summary, contract = built["summaries"][3], built["contract"]
    assert summary["problems"] == [] and summary["fmi"] == 3
    with zipfile.ZipFile(summary["fmu"]) as z:
        md = ElementTree.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert md.get("fmiVersion") == "3.0"
    assert f"binaries/x86_64-linux/{summary['model_identifier']}.so" in names and "sources/model_fmi3.c" in names
    variables = {v.get("name"): v for v in md.find("ModelVariables")}
    size = {name: variables[name].get("valueReference") for name in ("n_contacts", "n_sleepers")}
    assert variables["n_contacts"].get("start") == str(CONTACTS) and variables["n_sleepers"].get("start") == "2"
    for name in (*CONTRACT_INPUTS[contract], *CONTRACT_OUTPUTS[contract]):
        assert variables[name].find("Dimension").get("valueReference") == size["n_contacts"], name
    for name in SLEEPER_QUANTITIES:
        assert variables[name].find("Dimension").get("valueReference") == size["n_sleepers"], name
    assert variables["x"].get("start") == "0.0 -2.5"  # each element's own start value
    assert variables["mass"].find("Dimension") is None and variables["cross_coupling"].tag == "Boolean"
    assert "sleeper outputs at x = 0.349, 1.047 m" in md.get("description")  # what "the i-th position" points to
    if contract in FLAT_ON_BOTH:
        profile = variables["wheel_profile"]
        assert profile.tag == "Boolean" and profile.get("start") == "true false"
        assert profile.find("Dimension").get("valueReference") == size["n_contacts"]
        assert built["fmi3"]["flags"] == FLAT_ON_BOTH[contract]


def test_fmi3_outputs_equal_the_fmi2_fmus(built: dict) -> None:
    """Every output within EQUAL of its peak of the FMI 2.0 FMU's (the same C model and kernels behind both layers:
    the same arithmetic, so in fact identical), before and after the refused calls; the hanging sleeper's ballast
    force 0 while it hangs and positive once it has landed: the run passes both of its states."""
    two, three = built["fmi2"], built["fmi3"]
    got = np.array(three["outputs"] + three["continued"])
    peak = np.max(np.abs(two), axis=0)
    assert np.all(peak > 0)
    assert np.all(np.max(np.abs(got - two), axis=0) <= EQUAL * peak)
    hanging = two[:, fmi2_outputs(built["contract"]).index("Q_ballast[2]")]
    assert np.any(hanging == 0) and np.any(hanging > 0)


def test_fmi3_states_replay_the_same_outputs(built: dict) -> None:
    """A state saved by FMI 3.0, restored in its instance or serialized into a new one: the same steps give the same
    bits (one deterministic C model)."""
    three = built["fmi3"]
    assert three["restored"] == three["continued"] and three["deserialized"] == three["continued"]


def test_fmi3_refused_calls_are_errors_with_reasons(built: dict) -> None:
    three = built["fmi3"]
    assert three["statuses"] == {"output set": FMI3_ERROR, "unknown reference": FMI3_ERROR, "another size": FMI3_ERROR}
    log = "\n".join(three["_log"])
    assert "F is an output and cannot be set" in log and "is not a Float64 variable of this FMU" in log
    assert "n_sleepers is 2 in this FMU (compiled in)" in log


def test_the_python_runtime_has_no_fmi3(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    """Refused in one line before any kernel is built (pythonfmu has no FMI 3.0)."""
    with pytest.raises(SystemExit) as exit_status:
        main(["build", "contact", "--contract", "hertz", "--runtime", "python", "--fmi", "3",
              "--out", str(tmp_path / "RailContact.fmu")])
    assert exit_status.value.code == 2
    assert "3 with the native runtime only" in capsys.readouterr().err
    assert not (tmp_path / "RailContact.fmu").exists()
