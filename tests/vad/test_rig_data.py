"""The stored rig data set over supply and load conditions: its design (the paper's five dP
levels at the nominal condition and split, other rates, systoles and loads, some held out
whole), its size, `hemofmu rig-data` regenerating it byte for byte, and bad design files
refused with the file and key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.vad.conditions import CONDITIONS_FILE, DESIGN, read_conditions, read_design
from hemofmu.vad.measurements import series_files
from hemofmu.vad.rig import DATA, generate

STORED = read_conditions(DATA)
NOMINAL = {"BPM": 70.0, "SYS": 0.45}
SIZE_LIMIT = 10e6  # bytes, the whole stored data set


def factor_values(role: str, key: str) -> set:
    """The values of a condition factor (a SETTINGS key or "load") over the series of a role."""
    return {c.load if key == "load" else c.values[key] for c in STORED.values() if c.role == role}


def test_the_nominal_series_keep_the_papers_split() -> None:
    nominal = {name: c for name, c in STORED.items() if c.load == "nominal"
               and all(c.values[k] == v for k, v in NOMINAL.items())}
    roles = {c.set_difference: c.role for c in nominal.values()}
    assert roles == {190.0: "train", 215.0: "verify", 240.0: "train", 265.0: "verify",
                     290.0: "train"}


def test_other_conditions_and_held_out_ones() -> None:
    others = [c for c in STORED.values() if c.load != "nominal"
              or any(c.values[k] != v for k, v in NOMINAL.items())]
    assert len(others) >= 12
    assert len({c.values["BPM"] for c in STORED.values()}) >= 3
    assert len(factor_values("train", "SYS")) >= 2
    assert len(factor_values("train", "load")) >= 2
    for key in ("BPM", "SYS", "load"):  # a rate, a systole and a load never trained on
        assert factor_values("held-out", key) - factor_values("train", key), key


def test_the_data_set_is_compact_and_listed() -> None:
    files = series_files(DATA)
    assert sum(p.stat().st_size for p in files) < SIZE_LIMIT
    assert all(p.name.endswith(".csv.gz") for p in files)
    assert sorted(p.name for p in files) == sorted(f"{name}.csv.gz" for name in STORED)


def test_rig_data_regenerates_a_reduced_design_exactly(tmp_path: Path) -> None:
    names = ["sys35_dP215"]  # one short (12 s) series of the stored design
    assert main(["rig-data", "--out", str(tmp_path), "--series", *names]) == 0
    for name in names:
        path = f"{name}.csv.gz"
        assert (tmp_path / path).read_bytes() == (DATA / path).read_bytes()
    assert read_conditions(tmp_path)[names[0]].values == STORED[names[0]].values


@pytest.mark.slow
def test_rig_data_regenerates_the_stored_data_set_exactly(tmp_path: Path) -> None:
    assert main(["rig-data", "--out", str(tmp_path)]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(p.name for p in DATA.iterdir())
    for name in written:
        assert (tmp_path / name).read_bytes() == (DATA / name).read_bytes(), name


def test_the_stored_table_is_the_design_resolved() -> None:
    _, design = read_design()
    assert {c.name: (c.role, c.load, c.values) for c in design} == {
        c.name: (c.role, c.load, c.values) for c in STORED.values()}
    assert (DATA / CONDITIONS_FILE).exists()


@pytest.mark.parametrize(("old", "new", "key", "words"), [
    ('unit = "1/min", source = "nominal pump rate"', 'unit = "Hz"', "defaults.BPM",
     "unit 'Hz', expected '1/min'"),
    ('role = "held-out"', 'role = "test"', "series.bpm78_dP215.role", "expected one of"),
    ('load = "low"', 'load = "medium"', "series.low_dP215.load", "the design's loads are"),
    ('P_max = { value = 150.0, unit = "mmHg" }', 'P_mx = { value = 150.0, unit = "mmHg" }',
     "series.dP190.P_mx", "unknown setting"),
    ('C_afterload = { value = 1.9,', 'C_afterload = { value = -1.9,', "loads.low.C_afterload",
     "must be > 0"),
    ("seed = 2011", "seed = 1.5", "seed", "non-negative integer"),
])
def test_a_bad_design_names_file_and_key(tmp_path: Path, old: str, new: str, key: str,
                                         words: str) -> None:
    text = DESIGN.read_text()
    assert old in text
    path = tmp_path / "design.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as error:
        read_design(path)
    assert error.value.source == str(path)
    assert error.value.key == key
    assert words in error.value.message


def test_a_setting_outside_the_drivers_range_names_the_series(tmp_path: Path) -> None:
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.read_text().replace("value = 0.35,", "value = 0.9,", 1))
    with pytest.raises(InputError) as error:
        generate(tmp_path / "out", path, ["sys35_dP215"])
    assert error.value.source == f"{path} [series.sys35_dP215]"
    assert "SYS" in error.value.key
