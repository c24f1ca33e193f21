"""The measured-series CSV format (plain or gzip-compressed): the stored rig data loads;
every bad input is refused with a message naming the file and the line."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.vad.conditions import read_conditions
from hemofmu.vad.measurements import load_folder, load_series
from hemofmu.vad.rig import DATA, FLOW_PROBE_LAG, SAMPLE, flow_probe

HEADER = "t [s],P_pn [mmHg],P_in [mmHg],Q_in [ml/s],P_out [mmHg],Q_out [ml/s],dP [mmHg]"
ROWS = ["0.000,1,10,5,80,3,240", "0.002,2,11,6,81,4,240", "0.004,3,12,7,82,5,240",
        "0.006,4,13,8,83,6,240"]


def write(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "series.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_stored_rig_data_loads_in_canonical_units() -> None:
    series = load_folder(DATA)
    conditions = read_conditions(DATA)
    nominal = [s.set_difference for s in series if s.name.startswith("dP")]
    assert nominal == [190.0, 215.0, 240.0, 265.0, 290.0]
    for s in series:
        assert s.step == pytest.approx(SAMPLE)
        assert s.t[-1] == pytest.approx(conditions[s.name].values["duration"])
        assert s.set_difference == pytest.approx(conditions[s.name].set_difference)
        assert 50.0 < s["Q_out"].mean() < 150.0  # a pump flow of 3-9 L/min


def test_plain_and_compressed_files_read_alike(tmp_path: Path) -> None:
    text = "\n".join([HEADER, *ROWS]) + "\n"
    (tmp_path / "a.csv").write_text(text)
    (tmp_path / "b.csv.gz").write_bytes(gzip.compress(text.encode()))
    plain, packed = load_folder(tmp_path)
    assert (plain.name, packed.name) == ("a", "b")
    assert np.array_equal(plain["Q_out"], packed["Q_out"])


def test_a_broken_compressed_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "broken.csv.gz"
    path.write_bytes(b"not gzip at all")
    with pytest.raises(InputError) as error:
        load_series(path)
    assert error.value.source == str(path)


def test_units_are_converted(tmp_path: Path) -> None:
    header = ("# a comment line\n"
              "t [ms],P_pn [kPa],P_in [mmHg],Q_in [l/min],P_out [mmHg],Q_out [ml/s],dP [mmHg]")
    series = load_series(write(tmp_path, [header, "0,1,10,6,80,3,240", "2,1,10,6,80,3,240",
                                          "4,1,10,6,80,3,240"]))
    assert series.step == pytest.approx(2e-3)
    assert series["P_pn"][0] == pytest.approx(7.500617)
    assert series["Q_in"][0] == pytest.approx(100.0)


@pytest.mark.parametrize(("lines", "where", "words"), [
    ([HEADER.replace(",dP [mmHg]", ""), *(r.rsplit(",", 1)[0] for r in ROWS)], "line 1",
     "missing column(s) dP"),
    ([HEADER.replace("Q_out [ml/s]", "Q_out [gal/h]"), *ROWS], "line 1", "unknown unit 'gal/h'"),
    ([HEADER.replace("P_in [mmHg]", "P_in"), *ROWS], "line 1", "no unit"),
    ([HEADER, ROWS[0], ROWS[2], ROWS[1], ROWS[3]], "line 4", "does not increase"),
    ([HEADER, ROWS[0], ROWS[1], ROWS[3]], "line 4", "a gap"),
    ([HEADER, ROWS[0], ROWS[1].replace(",6,81", ",nan,81"), *ROWS[2:]], "line 3",
     "Q_in: not a finite number"),
    ([HEADER, ROWS[0], ROWS[1].replace(",6,81", ",,81"), *ROWS[2:]], "line 3", "Q_in"),
    ([HEADER, ROWS[0], ROWS[1].rsplit(",", 1)[0], *ROWS[2:]], "line 3", "dP"),
])
def test_bad_series_names_file_and_line(tmp_path: Path, lines: list[str], where: str,
                                        words: str) -> None:
    path = write(tmp_path, lines)
    with pytest.raises(InputError) as error:
        load_series(path)
    assert error.value.source == str(path)
    assert error.value.key == where
    assert words in error.value.message


def test_empty_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"no \*\.csv or \*\.csv\.gz"):
        load_folder(tmp_path)


def test_flow_probe_is_a_first_order_lag() -> None:
    step = flow_probe(np.concatenate([np.zeros(1), np.ones(200)]))
    k = np.arange(len(step))
    assert step == pytest.approx(1.0 - np.exp(-k * SAMPLE / FLOW_PROBE_LAG), rel=1e-12)
