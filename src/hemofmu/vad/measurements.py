"""Measured POLVAD series: the CSV format of the rig data and of a user's own measurements.

One file per series, `NAME.csv` or gzip-compressed `NAME.csv.gz` (the stored rig data).
The first row names the columns with their units, `name [unit]`;
every further row is one sample. Required columns (any order, more are ignored):

| column | meaning                                              | units accepted         |
|--------|------------------------------------------------------|------------------------|
| t      | time                                                 | s, ms                  |
| P_pn   | driver (supply) pressure                             | mmHg, kPa, Pa          |
| P_in   | inlet cannula pressure                               | mmHg, kPa, Pa          |
| Q_in   | inlet cannula flow, into the pump                    | ml/s, l/min, L/min     |
| P_out  | outlet cannula pressure                              | mmHg, kPa, Pa          |
| Q_out  | outlet cannula flow, out of the pump                 | ml/s, l/min, L/min     |
| dP     | set pressure difference of the driver, P_max - P_min | mmHg, kPa, Pa          |

Time must increase with a constant step (the sampling step Δ, within 1 %); a missing
sample (a gap), a repeated or decreasing time, an empty, non-numeric or non-finite value, a
missing column or an unknown unit is an InputError naming the file and the line.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError

COLUMNS = ("t", "P_pn", "P_in", "Q_in", "P_out", "Q_out", "dP")
PRESSURE = {"mmHg": 1.0, "kPa": 7.500617, "Pa": 7.500617e-3}
FLOW = {"ml/s": 1.0, "l/min": 1000.0 / 60.0, "L/min": 1000.0 / 60.0}
UNITS = {"t": {"s": 1.0, "ms": 1e-3}, "Q_in": FLOW, "Q_out": FLOW,
         **{name: PRESSURE for name in ("P_pn", "P_in", "P_out", "dP")}}
CANONICAL = {"t": "s", "Q_in": "ml/s", "Q_out": "ml/s",
             **{name: "mmHg" for name in ("P_pn", "P_in", "P_out", "dP")}}
STEP_TOLERANCE = 0.01  # relative deviation of a time step from the first one


@dataclass(frozen=True)
class Series:
    """One measured series in canonical units (s, mmHg, ml/s), named after its file."""

    name: str
    t: np.ndarray
    signals: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def step(self) -> float:
        """Sampling step Δ (s)."""
        return float(self.t[1] - self.t[0])

    @property
    def set_difference(self) -> float:
        """The driver's set pressure difference P_max - P_min of the series (mmHg, mean)."""
        return float(np.mean(self.signals["dP"]))


def parse_header(path: Path, header: list[str], line: int) -> dict[str, tuple[int, float]]:
    """Column name -> (index, factor to canonical units) from the `name [unit]` header."""
    found: dict[str, tuple[int, float]] = {}
    for index, cell in enumerate(header):
        name, _, rest = cell.strip().partition("[")
        name, unit = name.strip(), rest.rstrip("] ").strip()
        if name not in UNITS:
            continue
        if not rest:
            raise InputError(str(path), f"line {line}", f"column {name!r} has no unit ([unit])")
        if unit not in UNITS[name]:
            raise InputError(str(path), f"line {line}", f"column {name!r}: unknown unit {unit!r}; "
                             f"accepted {', '.join(UNITS[name])}")
        found[name] = (index, UNITS[name][unit])
    missing = [name for name in COLUMNS if name not in found]
    if missing:
        raise InputError(str(path), f"line {line}", f"missing column(s) {', '.join(missing)} "
                         f"(needs {', '.join(COLUMNS)})")
    return found


def parse_rows(path: Path, rows: list[tuple[int, list[str]]],
               columns: dict[str, tuple[int, float]]) -> np.ndarray:
    """Samples x COLUMNS in canonical units; a bad cell names its line in the file."""
    data = np.empty((len(rows), len(COLUMNS)))
    for k, (line, row) in enumerate(rows):
        for j, name in enumerate(COLUMNS):
            index, factor = columns[name]
            cell = row[index].strip() if index < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InputError(str(path), f"line {line}",
                                 f"column {name}: not a finite number ({cell!r})")
            data[k, j] = value * factor
    return data


def plain_rows(body: str, columns: dict[str, tuple[int, float]]) -> np.ndarray | None:
    """Samples x COLUMNS in canonical units read at once (np.loadtxt) when the rows are
    plain (no comment, quote or blank line) and every cell a finite number; else None, and
    parse_rows reads them (and names a bad cell)."""
    if not body.strip() or "#" in body or '"' in body or "\n\n" in "\n" + body.rstrip("\n"):
        return None
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2,
                          usecols=[columns[name][0] for name in COLUMNS])
    except (ValueError, IndexError):
        return None
    return data * [columns[name][1] for name in COLUMNS] if np.all(np.isfinite(data)) else None


def check_time(path: Path, t: np.ndarray, lines: list[int]) -> None:
    """Strictly increasing time with a constant step; else the first bad line is named."""
    if len(t) < 3:
        raise InputError(str(path), "-", f"only {len(t)} samples")
    steps = np.diff(t)
    decreasing = np.flatnonzero(steps <= 0.0)
    if decreasing.size:
        k = int(decreasing[0])
        raise InputError(str(path), f"line {lines[k + 1]}",
                         f"time {t[k + 1]:g} s does not increase (previous {t[k]:g} s)")
    uneven = np.flatnonzero(np.abs(steps - steps[0]) > STEP_TOLERANCE * steps[0])
    if uneven.size:
        k = int(uneven[0])
        raise InputError(str(path), f"line {lines[k + 1]}", f"time step {steps[k]:g} s "
                         f"differs from the sampling step {steps[0]:g} s (a gap or uneven step)")


def series_name(path: Path) -> str:
    """The series' name: its file name without `.csv` or `.csv.gz`."""
    return path.name.removesuffix(".gz").removesuffix(".csv")


def read_text(path: Path) -> str:
    """The text of a series file, decompressed if it ends in `.gz`."""
    try:
        return (gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz"
                else path.read_text())
    except OSError as exc:
        raise InputError(str(path), "-", f"cannot read: {exc.strerror or exc}") from None
    except (EOFError, UnicodeDecodeError, zlib.error) as exc:
        raise InputError(str(path), "-", f"not a gzip-compressed CSV text: {exc}") from None


def split_header(path: Path, text: str) -> tuple[int, list[str], str]:
    """(line number, cells) of the header, the first line that is neither blank nor a
    comment, and the text after it."""
    handle = io.StringIO(text)
    for number, line in enumerate(handle, 1):
        if line.strip() and not line.lstrip().startswith("#"):
            return number, next(csv.reader([line])), handle.read()
    raise InputError(str(path), "line 1", "empty file")


def load_series(path: Path) -> Series:
    """Read and check one measured series (see the module docstring for the format)."""
    header_line, header, body = split_header(path, read_text(path))
    columns = parse_header(path, header, header_line)
    data = plain_rows(body, columns)
    if data is None:
        reader = csv.reader(io.StringIO(body))
        rows = [(header_line + reader.line_num, row) for row in reader
                if row and not row[0].lstrip().startswith("#")]
        data, lines = parse_rows(path, rows, columns), [line for line, _ in rows]
    else:
        lines = list(range(header_line + 1, header_line + 1 + len(data)))
    check_time(path, data[:, 0], lines)
    return Series(series_name(path), data[:, 0],
                  {name: data[:, j] for j, name in enumerate(COLUMNS) if name != "t"})


def series_files(folder: Path) -> list[Path]:
    """The `*.csv` and `*.csv.gz` series files of a folder, by series name."""
    return sorted([*folder.glob("*.csv"), *folder.glob("*.csv.gz")], key=series_name)


def load_folder(folder: Path) -> list[Series]:
    """Every series file of a folder (series_files), sorted by set pressure difference (then
    by name); all must share Δ."""
    paths = series_files(folder)
    if not paths:
        raise InputError(str(folder), "-", "no *.csv or *.csv.gz series in the folder")
    loaded = sorted(((load_series(p), p) for p in paths), key=lambda sp: sp[0].set_difference)
    first = loaded[0][0]
    for s, path in loaded[1:]:
        if abs(s.step - first.step) > STEP_TOLERANCE * first.step:
            raise InputError(str(path), "-", f"sampling step {s.step:g} s differs from "
                             f"{first.name}'s {first.step:g} s")
    return [s for s, _ in loaded]


def write_series(path: Path, series: Series, comments: list[str]) -> None:
    """Write a series in the format `load_series` reads (canonical units, comment lines);
    gzip-compressed (no time stamp, so the bytes depend on the data only) if `path` ends
    in `.gz`."""
    lines = [f"# {text}" for text in comments]
    lines.append(",".join(f"{name} [{CANONICAL[name]}]" for name in COLUMNS))
    data = np.column_stack([series.t, *[series[name] for name in COLUMNS[1:]]])
    lines += [",".join(f"{v:.6g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    if path.suffix == ".gz":
        path.write_bytes(gzip.compress(text.encode(), compresslevel=9, mtime=0))
    else:
        path.write_text(text)
