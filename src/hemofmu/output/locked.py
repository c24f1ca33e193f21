"""Locked reference results: per scenario, the reference solver's summary at periodic steady
state with a stated tolerance per index, stored as JSON beside the tests; the table of
measured indices in the docs (TABLE_PAGE) is rendered from these files and nowhere else.

    hemofmu lock-references          regenerate tests/reference/*.json and that table

Tolerances: 0.5 % relative for every index (LOCK_RTOL), plus an absolute floor for indices
near zero, by unit or the index's own (its record in hemofmu.solve.catalogue). Run facts the
catalogue marks as not locked (beats simulated, events located, the last periodic change)
are properties of a solver, not of the model.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hemofmu.solve.catalogue import INDICES, LOCK_RTOL, index_record

NOT_LOCKED = frozenset(r.key for r in INDICES if not r.locked)
# the measured table's compact rows (docs/measured.md): (label, catalogue keys joined by '/',
# decimals)
TABLE_ROWS = (
    ("cardiac output (native), L/min", "cardiac_output_l_min", 2),
    ("total systemic flow, L/min", "total_systemic_flow_l_min", 2),
    ("aortic systolic / diastolic, mmHg", "aortic_systolic_mmhg/aortic_diastolic_mmhg", 1),
    ("aortic mean, mmHg", "aortic_mean_mmhg", 1),
    ("mean LA / RA, mmHg", "la_mean_mmhg/ra_mean_mmhg", 1),
    ("PA systolic / diastolic, mmHg", "pa_systolic_mmhg/pa_diastolic_mmhg", 1),
    ("LV EF", "lv_ejection_fraction", 3),
    ("LV EDV, ml / LV peak, mmHg", "lv_edv_ml/lv_peak_pressure_mmhg", 1),
    ("coronary flow, ml/min", "coronary_flow_ml_min", 1),
    ("coronary diastolic fraction", "coronary_diastolic_fraction", 3),
    ("coronary venous mean / max, mmHg", "coronary_venous_mean_mmhg/coronary_venous_max_mmhg",
     1),
    ("capillary-to-vein minimum, ml/s", "capillary_to_vein_min_ml_s", 2),
    ("pump flow, L/min / stroke volume, ml", "vad_flow_l_min/vad_stroke_volume_ml", 1),
    ("pump beats with full fill / full empty",
     "vad_full_fill_beat_fraction/vad_full_empty_beat_fraction", 2),
)
TABLE_COLUMNS = ("normal", "lhf", "rhf", "cso", "lvad", "lvad_co", "lvad_counter", "lvad_apex",
                  "rvad", "bivad")
TABLE_PAGE = "docs/measured.md"  # the page holding the table, relative to the checkout
TABLE_BEGIN = "<!-- locked-indices:begin (hemofmu lock-references) -->"
TABLE_END = "<!-- locked-indices:end -->"


def locked_entries(summary: dict) -> dict[str, dict]:
    """The lockable indices of a summary with their tolerances; a key the catalogue lacks
    is a KeyError (give the index a record first)."""
    entries = {}
    for key, value in summary.items():
        if key in NOT_LOCKED:
            continue
        record = index_record(key)
        if isinstance(value, bool):
            entries[key] = {"value": value}
        else:
            entries[key] = {"value": float(value), "rtol": LOCK_RTOL, "atol": record.lock_atol}
    return entries


def write_locked(folder: Path, name: str, summary: dict, solver: str) -> Path:
    """Write tests/reference/NAME.json."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    content = {"scenario": name, "solver": solver, "regenerate": "hemofmu lock-references",
               "indices": locked_entries(summary)}
    path.write_text(json.dumps(content, indent=2) + "\n")
    return path


def load_locked(folder: Path) -> dict[str, dict]:
    """Every locked scenario in `folder`: name -> its indices with tolerances."""
    return {path.stem: json.loads(path.read_text())["indices"]
            for path in sorted(folder.glob("*.json"))}


def mismatches(summary: dict, locked: dict) -> list[str]:
    """The locked indices that `summary` misses or does not reproduce within tolerance."""
    problems = []
    for key, entry in locked.items():
        if key not in summary:
            problems.append(f"{key}: missing")
            continue
        value, expected = summary[key], entry["value"]
        if isinstance(expected, bool):
            ok = value is expected
        else:
            ok = math.isclose(value, expected, rel_tol=entry["rtol"], abs_tol=entry["atol"])
        if not ok:
            problems.append(f"{key}: {value!r}, locked {expected!r}")
    return problems


def measured_table(locked: dict[str, dict], rows: tuple[tuple[str, str, int], ...] = TABLE_ROWS,
                 columns: tuple[str, ...] = TABLE_COLUMNS) -> str:
    """A Markdown table of locked indices: (label, key, decimals) per row, a scenario per
    column; a key joined by '/' shows several indices in one cell."""
    lines = ["| index | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for label, keys, decimals in rows:
        cells = []
        for key in keys.split("/"):
            index_record(key)  # a row names catalogue indices only
        for name in columns:
            values = [locked[name].get(key, {}).get("value") for key in keys.split("/")]
            cells.append(" / ".join(f"{v:.{decimals}f}" for v in values if v is not None))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replace_between_markers(text: str, block: str) -> str:
    """`text` with the part between TABLE_BEGIN and TABLE_END replaced by `block`."""
    start, end = text.index(TABLE_BEGIN) + len(TABLE_BEGIN), text.index(TABLE_END)
    return text[:start] + "\n" + block + "\n" + text[end:]
