"""Bad input found by review: each gives one InputError naming the file and the key."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.model import load_model

MODELS = Path(__file__).resolve().parents[2] / "models"

CASES = {
    "overrides not a table": ("scenarios/normal.toml", "duration = 120.0",
                              "duration = 120.0\noverrides = 3", "normal", "overrides"),
    "infinite duration": ("scenarios/normal.toml", "duration = 120.0", "duration = inf",
                          "normal", "duration"),
    "nan duration": ("scenarios/normal.toml", "duration = 120.0", "duration = nan",
                     "normal", "duration"),
    "unknown event key": ("scenarios/cso.toml", 'unit = "mmHg*s/ml"\n',
                          'unit = "mmHg*s/ml"\nsourc = "x"\n', "cso", "events[0].sourc"),
    "event on a fixed parameter": ("scenarios/cso.toml", 'parameter = "R_ven"',
                                   'parameter = "blood_volume"', "cso", "blood_volume"),
    "signal with three names": ("circulation.toml", '["LH.ventricle.pressure", "CC.P_lv"],',
                                '["LH.ventricle.pressure", "CC.P_lv", "x.y"],', "normal",
                                "signals"),
    "alias that is already a variable": ("circulation.toml", 'R_ven = "CC.R_ven"',
                                         'R_ven = "CC.R_ven"\nP_lv = "CC.R_ex"', "normal",
                                         "aliases.P_lv"),
    "systole longer than the beat": ("scenarios/normal.toml", "duration = 120.0",
                                     'duration = 120.0\n[overrides]\n"pacemaker.Tsys0" = '
                                     '{ value = 2.0, unit = "s" }', "normal", "pacemaker"),
    "block ports not a table": ("circulation.toml",
                                'ports = { inlet = "veins.port", outlet = '
                                '"venous_resistance.outlet" }',
                                'ports = "veins.port"', "normal", "blocks.PVC.ports"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_clear_error(case: str, tmp_path: Path) -> None:
    relative, old, new, scenario, key = CASES[case]
    root = tmp_path / "models"
    shutil.copytree(MODELS, root)
    path = root / relative
    text = path.read_text()
    assert text.count(old) == 1
    path.write_text(text.replace(old, new))
    with pytest.raises(InputError) as error:
        load_model(scenario, root)
    assert error.value.key == key
    assert error.value.source.endswith(relative)


@pytest.mark.parametrize("duration", ["inf", "nan", "-1"])
def test_cli_rejects_non_finite_durations(duration: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    assert main(["simulate", "normal", "--duration", duration, "--out", str(out)]) == 2
    assert "--duration" in capsys.readouterr().err
    assert not out.exists()
