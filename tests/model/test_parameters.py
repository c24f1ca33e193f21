"""Parameter files: loaded values, and every kind of bad entry naming the file and the key."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.model.parameters import normalise_unit

LA_C = 'C = { value = 19.23, unit = "ml/mmHg", source = "Ursino 1998 (C_la)" }'
LA_V0 = 'V0 = { value = 25.0, unit = "ml", source = "Ursino 1998 (V_u,la)" }'
SA_R = 'R = { value = 0.06, unit = "mmHg*s/ml", source = "Ursino 1998 (R_sa)" }'
SA_C = 'C = { value = 0.28, unit = "ml/mmHg", source = "Ursino 1998 (C_sa)" }'
AO_R_OPEN = ('R_open = { value = 1.0e-3, unit = "mmHg*s/ml", '
             'source = "assumed: near-ideal diode as in Ursino 1998 (L)" }\n'
             'R_closed = { value = 1.0e5, unit = "mmHg*s/ml", source = "assumed: tight valve (L)" }'
             '\n\n[values.SAC.arteries]')
LV_EMAX = 'Emax = { value = 2.95, unit = "mmHg/ml", source = "Ursino 1998 (E_max,lv)" }'
CC_R_EX = ('R_ex = { value = 4.92, unit = "mmHg*s/ml", source = "PARAMETERS.md s.4 (6.0), '
           'x0.82 with the other coronary resistances; sets the venous pressure under sinus '
           'occlusion (L)" }')


def parameter_file(root: Path) -> Path:
    return root / "parameters" / "Ursino1998.toml"


def load_error(root: Path) -> InputError:
    with pytest.raises(InputError) as info:
        load_model("normal", root)
    return info.value


def assert_names(error: InputError, path: Path | str, key: str) -> None:
    """The error's source is the file, its key the parameter, and the message says both."""
    assert error.source == str(path)
    assert error.key == key
    assert str(path) in str(error)
    assert key in str(error)


def test_values_loaded_from_the_file() -> None:
    model = load_model("normal")
    assert model.value("LH.atrium.C") == 19.23
    assert model.value("HR") == 75.0
    assert model.value("pacemaker.HR") == 75.0
    assert model.value("SAC.arterial_line.L") == pytest.approx(0.22e-3)
    assert model.value("blood_volume") == 5100.0
    assert model.parameters.shape == (len(model.dae.p_names),)
    assert np.all(np.isfinite(model.parameters))


def test_every_positive_parameter_is_positive() -> None:
    model = load_model("normal")
    for name, value in zip(model.dae.p_names, model.parameters, strict=True):
        if model.dae.parameter_specs[name].positive:
            assert value > 0.0, name


def test_unit_comparison_ignores_white_space(models_copy: Path, edit: Callable) -> None:
    edit(parameter_file(models_copy), SA_R, SA_R.replace("mmHg*s/ml", "mmHg * s / ml"))
    assert normalise_unit("mmHg * s / ml") == "mmHg*s/ml"
    assert load_model("normal", models_copy).value("SAC.arterial_line.R") == 0.06


def test_negative_unstressed_volume_is_allowed(models_copy: Path, edit: Callable) -> None:
    edit(parameter_file(models_copy), LA_V0, LA_V0.replace("25.0", "-5.0"))
    assert load_model("normal", models_copy).value("LH.atrium.V0") == -5.0


@pytest.mark.parametrize(("line", "unit", "key"), [
    (LA_C, "ml", "LH.atrium.C"),
    (SA_R, "mmHg/ml", "SAC.arterial_line.R"),
    (LV_EMAX, "mmHg/l", "LH.ventricle.Emax"),
])
def test_wrong_unit(models_copy: Path, edit: Callable, line: str, unit: str, key: str) -> None:
    path = parameter_file(models_copy)
    old_unit = line.split('unit = "')[1].split('"')[0]
    edit(path, line, line.replace(f'unit = "{old_unit}"', f'unit = "{unit}"'))
    error = load_error(models_copy)
    assert_names(error, path, key)
    assert unit in error.message


@pytest.mark.parametrize("replacement", ['', 'unit = "", ', 'unit = "  ", ', 'unit = 3, '])
def test_missing_unit(models_copy: Path, edit: Callable, replacement: str) -> None:
    path = parameter_file(models_copy)
    edit(path, LA_C, LA_C.replace('unit = "ml/mmHg", ', replacement))
    error = load_error(models_copy)
    assert_names(error, path, "LH.atrium.C")
    assert "unit" in error.message


@pytest.mark.parametrize("literal", ["nan", "inf", "-inf", "+inf"])
@pytest.mark.parametrize(("line", "value", "key"), [
    (LA_C, "19.23", "LH.atrium.C"),
    (LA_V0, "25.0", "LH.atrium.V0"),
])
def test_non_finite_value(models_copy: Path, edit: Callable, literal: str, line: str, value: str,
                          key: str) -> None:
    path = parameter_file(models_copy)
    edit(path, line, line.replace(f"value = {value}", f"value = {literal}"))
    error = load_error(models_copy)
    assert_names(error, path, key)
    assert "finite" in error.message


@pytest.mark.parametrize(("line", "value", "key"), [
    (SA_R, "0.06", "SAC.arterial_line.R"),
    (SA_C, "0.28", "SAC.arteries.C"),
    (LA_C, "19.23", "LH.atrium.C"),
    (LV_EMAX, "2.95", "LH.ventricle.Emax"),
])
@pytest.mark.parametrize("bad", ["0.0", "-1.5"])
def test_non_positive_value(models_copy: Path, edit: Callable, line: str, value: str, key: str,
                            bad: str) -> None:
    path = parameter_file(models_copy)
    edit(path, line, line.replace(f"value = {value}", f"value = {bad}"))
    error = load_error(models_copy)
    assert_names(error, path, key)
    assert "> 0" in error.message


def test_non_positive_valve_resistance(models_copy: Path, edit: Callable) -> None:
    path = parameter_file(models_copy)
    edit(path, AO_R_OPEN, AO_R_OPEN.replace("value = 1.0e-3", "value = 0", 1))
    assert_names(load_error(models_copy), path, "LH.aortic_valve.R_open")


@pytest.mark.parametrize("bad", ['"19.23"', "true", "[19.23]"])
def test_value_not_a_number(models_copy: Path, edit: Callable, bad: str) -> None:
    path = parameter_file(models_copy)
    edit(path, LA_C, LA_C.replace("value = 19.23", f"value = {bad}"))
    error = load_error(models_copy)
    assert_names(error, path, "LH.atrium.C")
    assert "number" in error.message


def test_unknown_field_in_entry(models_copy: Path, edit: Callable) -> None:
    path = parameter_file(models_copy)
    edit(path, LA_C, LA_C.replace(" }", ', note = "x" }'))
    assert_names(load_error(models_copy), path, "LH.atrium.C")


@pytest.mark.parametrize(("table", "key"), [("[values.LH.atrium]", "LH.atrium.Cx"),
                                            ("[values.pacemaker]", "pacemaker.Cx")])
def test_unknown_parameter(models_copy: Path, edit: Callable, table: str, key: str) -> None:
    path = parameter_file(models_copy)
    edit(path, f"{table}\n", f'{table}\nCx = {{ value = 1.0, unit = "ml/mmHg" }}\n')
    error = load_error(models_copy)
    assert_names(error, path, key)
    assert "unknown parameter" in error.message


def test_unknown_top_level_parameter(models_copy: Path, edit: Callable) -> None:
    path = parameter_file(models_copy)
    edit(path, "[values]\n", '[values]\nhematocrit = { value = 0.45, unit = "1" }\n')
    assert_names(load_error(models_copy), path, "hematocrit")


def test_missing_parameter_names_the_key(models_copy: Path, edit: Callable) -> None:
    edit(parameter_file(models_copy), LA_C + "\n", "")
    error = load_error(models_copy)
    assert error.key == "LH.atrium.C"
    assert "missing" in error.message


@pytest.mark.parametrize(("file", "line", "key"), [("Ursino1998", LA_C, "LH.atrium.C"),
                                                    ("Coronary", CC_R_EX, "CC.R_ex")])
def test_missing_parameter_names_the_files(models_copy: Path, edit: Callable, file: str,
                                           line: str, key: str) -> None:
    """A missing value could belong in any base file: the error names them all, in order."""
    folder = models_copy / "parameters"
    edit(folder / f"{file}.toml", line + "\n", "")
    error = load_error(models_copy)
    joined = f"{folder / 'Ursino1998.toml'} + {folder / 'Coronary.toml'}"
    assert_names(error, joined, key)
    assert "missing" in error.message


@pytest.mark.parametrize(("old", "new"), [
    ("[values.LH.atrium]\n", "[values.LH.atrium\n"),
    (LA_C, LA_C.replace(" }", "")),
    (LA_C, LA_C + "\n" + LA_C),
])
def test_malformed_toml(models_copy: Path, edit: Callable, old: str, new: str) -> None:
    path = parameter_file(models_copy)
    edit(path, old, new)
    error = load_error(models_copy)
    assert error.source == str(path)
    assert "malformed TOML" in error.message
    assert str(path) in str(error)


def test_missing_values_table(models_copy: Path) -> None:
    path = parameter_file(models_copy)
    path.write_text('title = "empty"\n')
    assert_names(load_error(models_copy), path, "values")


def test_with_values_checks_like_a_file() -> None:
    model = load_model("normal")
    faster = model.with_values({"HR": 90.0})
    assert faster.value("pacemaker.HR") == 90.0
    assert model.value("HR") == 75.0
    for changes, key in [({"SAC.arterial_line.R": 0.0}, "SAC.arterial_line.R"),
                         ({"LH.atrium.C": math.nan}, "LH.atrium.C"),
                         ({"no.such": 1.0}, "no.such")]:
        with pytest.raises(InputError) as info:
            model.with_values(changes)
        assert info.value.key == key


def test_one_resolver_of_parameter_names() -> None:
    """A full path, an alias and a unique dotted suffix name the same parameter; an ambiguous
    suffix lists the candidates; an unknown name is an InputError naming origin and name."""
    dae = load_model("normal").dae
    for name in ("LH.ventricle.Emax", "Emax_lv"):
        assert dae.parameter_name(name, "test") == "LH.ventricle.Emax"
    assert dae.parameter_name("mitral_valve.R_open", "test") == "LH.mitral_valve.R_open"
    assert dae.p_names[dae.parameter_index("HR", "test")] == "pacemaker.HR"
    with pytest.raises(InputError) as ambiguous:
        dae.parameter_name("ventricle.Emax", "test")
    assert "LH.ventricle.Emax" in ambiguous.value.message
    assert "RH.ventricle.Emax" in ambiguous.value.message
    with pytest.raises(InputError) as unknown:
        dae.parameter_name("no.such", "somewhere.toml")
    assert (unknown.value.source, unknown.value.key) == ("somewhere.toml", "no.such")


def test_parameters_after_events_apply_each_event_in_time_order() -> None:
    """lvad_start switches the driver on at 30 s: the start values are 0 mmHg, the values
    after the events 200 and -40 mmHg; nothing else changes."""
    model = load_model("lvad_start")
    after = model.parameters_after_events()
    changed = {model.dae.p_names[k] for k in np.flatnonzero(after != model.parameters)}
    assert changed == {model.dae.parameter_name(n, "test") for n in ("P_max", "P_min")}
    assert after[model.dae.parameter_index("P_max", "test")] == 200.0
    assert after[model.dae.parameter_index("P_min", "test")] == -40.0
    assert model.value("P_max") == 0.0
