"""The page's per-beat indices (static/indices.js) against the index catalogue's own numpy
statistics, on the same samples: every record the page shows, one beat of made-up signals."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hemofmu.model import load_model
from hemofmu.solve.catalogue import index_record
from hemofmu.web.manifest import index_records, page_computes
from hemofmu.web.site import STATIC

pytestmark = pytest.mark.skipif(shutil.which("node") is None, reason="needs node")

SCRIPT = """
const { statistic, BeatIndices } = require(process.argv[2]);
const input = JSON.parse(require("fs").readFileSync(0, "utf8"));
const values = {};
for (const record of input.records) {
  values[record.key] = statistic(record, input.t, record.signals.map((s) => input.signals[s]));
}
const names = [...Object.keys(input.signals), "phase"];
const beats = new BeatIndices(input.records, names, "phase");
const finished = [];
input.t.forEach((t, k) => {
  const beat = beats.add(t, [...Object.values(input.signals).map((v) => v[k]), input.phase[k]]);
  if (beat) finished.push(beat);
});
console.log(JSON.stringify({ values, finished }));
"""


def test_the_page_computes_the_catalogue_statistics(tmp_path: Path) -> None:
    daes = [load_model(name).dae for name in ("normal", "lvad")]
    records = index_records(daes)
    keys = [r["key"] for r in records]
    assert {"heart_rate_bpm", "cardiac_output_l_min", "lv_ejection_fraction",
            "aortic_mean_mmhg", "la_mean_mmhg", "vad_flow_l_min"} <= set(keys)
    t = np.cumsum(np.r_[0.0, 0.004 + 0.002 * np.abs(np.sin(np.arange(199)))])  # uneven, s
    signals = sorted({s for r in records for s in r["signals"]})
    data = {s: (50 + 40 * np.sin(2 * np.pi * t / t[-1] + k)).tolist()
            for k, s in enumerate(signals)}
    phase = (t / t[-1]).tolist()  # one beat: 0 -> 1
    phase[-1] = 1.0
    script = tmp_path / "indices.js"
    script.write_text(SCRIPT)
    found = subprocess.run(["node", str(script), str(STATIC / "indices.js")],
                           input=json.dumps({"records": records, "t": t.tolist(),
                                             "signals": data, "phase": phase}),
                           capture_output=True, text=True, check=True)
    answer = json.loads(found.stdout)
    for key in keys:
        record = index_record(key)
        expected = record.statistic.function(t, *[np.array(data[s]) for s in record.signals])
        assert answer["values"][key] == pytest.approx(expected, rel=1e-12), key
    [beat] = answer["finished"]  # the beat from phase 0 to 1, its indices the same
    assert beat["start"] == 0.0 and beat["end"] == pytest.approx(t[-1])
    assert beat["values"] == pytest.approx(answer["values"], rel=1e-12)


def test_only_computable_records_are_on_the_page() -> None:
    dae = load_model("normal").dae
    shown = {r["key"] for r in index_records([dae])}
    assert "vad_flow_l_min" not in shown  # no pump in `normal`
    assert "coronary_diastolic_fraction" not in shown  # no statistic the page has
    assert all(page_computes(index_record(key), dae) for key in shown)
