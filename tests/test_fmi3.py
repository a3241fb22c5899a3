"""The FMI 3.0 RailTrack FMU (native runtime, `build_fmu.py --fmi 3`): the same model as the FMI 2.0 FMU behind
a second FMI layer (fmi/model_fmi3.c over rail_model.c): F, x, v, w, w_pred, C0, C1 arrays sized by the
structural parameter n_contacts, x_obs and w_obs by n_observers. Validated by fmpy, simulated with
simulate_fmu, outputs equal to the FMI 2.0 FMU's, refusals as fmi3Error, states round trip."""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmu_runner import run

from railgreen.build import build_railtrack_fmu
from railgreen.green import PAPER_F_MAX_HZ
from railgreen.kernel import KernelSettings

COARSE = KernelSettings(dt=1e-4, f_max=PAPER_F_MAX_HZ)
EQUAL = 1e-12  # of the peak: one C model behind both layers, so in fact identical
STEPS = 60


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[int, dict]:
    tmp = tmp_path_factory.mktemp("fmi3")
    return {fmi: build_railtrack_fmu(contacts=2, observers=(0.0,), out=tmp / f"RailTrack{fmi}.fmu", settings=COARSE,
                                     progress=False, runtime="native", fmi=fmi) for fmi in (2, 3)}


def test_fmi3_fmu_is_valid_and_declares_arrays(fmus: dict[int, dict]) -> None:
    assert fmus[3]["problems"] == []
    with zipfile.ZipFile(fmus[3]["fmu"]) as z:
        md = ElementTree.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert md.get("fmiVersion") == "3.0"
    cs = md.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUState"] == cs["canSerializeFMUState"] == "true"
    assert f"binaries/x86_64-linux/{cs['modelIdentifier']}.so" in names and "resources/kernel.bin" in names
    variables = {v.get("name"): v for v in md.find("ModelVariables")}
    assert variables["n_contacts"].tag == "UInt64" and variables["n_contacts"].get("causality") == "structuralParameter"
    size_vr = variables["n_contacts"].get("valueReference")
    for name in ("F", "x", "v", "w", "w_pred", "C0", "C1"):
        assert variables[name].find("Dimension").get("valueReference") == size_vr, name
        assert variables[name].get("unit"), name
    assert variables["x"].get("start") == "0.0 -2.5"  # each element's own start value


def test_fmi3_outputs_equal_the_fmi2_fmus(fmus: dict[int, dict]) -> None:
    three = run("fmi3_drive", fmu=fmus[3]["fmu"], dt=COARSE.dt, steps=STEPS)
    two = np.array(run("two_contacts", fmu=fmus[2]["fmu"], dt=COARSE.dt, steps=STEPS)["outputs"])
    got = np.array(three["outputs"])
    assert three["sizes"] == [2, 1]
    assert np.max(np.abs(got - two)) <= EQUAL * np.max(np.abs(two))


def test_fmi3_refusals_and_states(fmus: dict[int, dict]) -> None:
    result = run("fmi3_drive", fmu=fmus[3]["fmu"], dt=COARSE.dt, steps=20)
    assert result["statuses"] == {"fractional step": 3, "another size": 3, "output set": 3}  # fmi3Error
    log = "\n".join(result["_log"])
    assert "integer multiple of the kernel time step" in log and "compiled in" in log
    assert result["again_equal"] and result["other_equal"]


def test_fmi3_runs_in_simulate_fmu(fmus: dict[int, dict]) -> None:
    """fmpy's simulate_fmu with array start values: a static load gives the FMI 2.0 FMU's static deflection."""
    three = run("fmi3_simulate", fmu=fmus[3]["fmu"], dt=COARSE.dt, stop=0.01, start={"F": [1.0, 2.0]})
    two = run("drive", fmu=fmus[2]["fmu"], inputs={"F[1]": [1.0] * 101, "F[2]": [2.0] * 101, "x[1]": [0.0] * 101,
                                                   "x[2]": [-2.5] * 101}, h=COARSE.dt, outputs=["w[1]", "w[2]", "w_obs[1]"])
    expected = np.array(two["outputs"])[:, -1]
    assert np.allclose(three["w"] + three["w_obs"], expected, rtol=1e-12, atol=0)
