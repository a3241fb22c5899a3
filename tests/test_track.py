"""Track parameters: units, validation with clear messages, TOML round trip, content hash."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from railgreen import FIELDS, TrackParameterError, TrackParameters, default_track_path
from railgreen.units import UnitError, parse_unit, to_si


def _paper_dict() -> dict:
    return tomllib.loads(default_track_path().read_text())


def test_units_convert_paper_notation_to_si() -> None:
    assert to_si("280 MN/m", (1, 0, -2)) == pytest.approx(2.8e8)
    assert to_si("63 kN s/m", (1, 0, -1)) == pytest.approx(6.3e4)
    assert to_si("23.14e-6 m^4", (0, 4, 0)) == pytest.approx(2.314e-5)
    assert to_si("114.3 kN m/rad", (1, 2, -2)) == pytest.approx(1.143e5)
    assert to_si("0.82 kg m^2", (1, 2, 0)) == pytest.approx(0.82)
    assert to_si("698 mm", (0, 1, 0)) == pytest.approx(0.698)
    assert parse_unit("GPa") == (1e9, (1, -1, -2))


def test_units_reject_wrong_dimension_and_garbage() -> None:
    with pytest.raises(UnitError, match="expected N/m"):
        to_si("280 kN s/m", (1, 0, -2))
    with pytest.raises(UnitError, match="unknown unit"):
        to_si("3 furlongs", (0, 1, 0))
    with pytest.raises(UnitError):
        to_si("fast", (0, 1, 0))


def test_paper_track_loads_in_si(track: TrackParameters) -> None:
    assert track.d == 0.698
    assert track.k_rz == pytest.approx(2.8e8)
    assert track.c_ra == pytest.approx(25.7)
    assert track.rho == pytest.approx(56 / 7.134e-3)


def test_toml_round_trip_is_bit_identical(track: TrackParameters, tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    track.to_toml(path)
    again = TrackParameters.from_toml(path)
    assert again == track
    assert again.content_hash() == track.content_hash()


def test_hash_changes_with_any_parameter(track: TrackParameters) -> None:
    hashes = {track.content_hash()}
    for f in FIELDS:
        hashes.add(track.replace(**{f.attribute: getattr(track, f.attribute) * (1 + 1e-12) + 1e-15}).content_hash())
    assert len(hashes) == len(FIELDS) + 1


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("rail", "mass_per_length", "-56 kg/m", r"rail\.mass_per_length .* must be > 0"),
        ("pad", "stiffness_vertical", 0.0, r"pad\.stiffness_vertical .* must be > 0"),
        ("sleeper", "spacing", "0 m", r"sleeper\.spacing .* must be > 0"),
        ("pad", "damping_vertical", -1.0, r"pad\.damping_vertical .* must be >= 0"),
        ("ballast", "stiffness_vertical", "180 MN s/m", r"ballast\.stiffness_vertical: .*expected N/m"),
        ("rail", "youngs_modulus", "210 GN", r"rail\.youngs_modulus: .*expected Pa"),
    ],
)
def test_invalid_values_name_the_field(section: str, key: str, value: object, message: str) -> None:
    data = _paper_dict()
    data[section][key] = value
    with pytest.raises(TrackParameterError, match=message):
        TrackParameters.from_dict(data)


def test_missing_and_unknown_keys_are_reported() -> None:
    data = _paper_dict()
    del data["lever_arms"]["rail_axis_to_pad"]
    with pytest.raises(TrackParameterError, match=r"missing lever_arms\.rail_axis_to_pad"):
        TrackParameters.from_dict(data)
    data = _paper_dict()
    data["pad"]["stiffnes_vertical"] = 1.0
    with pytest.raises(TrackParameterError, match=r"unknown parameter pad\.stiffnes_vertical"):
        TrackParameters.from_dict(data)


def test_bad_files_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(TrackParameterError, match="not found"):
        TrackParameters.from_toml(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[rail\nmass = 1")
    with pytest.raises(TrackParameterError, match="not valid TOML"):
        TrackParameters.from_toml(broken)
