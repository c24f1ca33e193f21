"""codegen/render: modelDescription.xml and hm_model.h rendered from the variable table
agree with it (read back by fmpy, and the header compiled and its values printed by C)."""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from hemofmu.codegen.render import model_description, model_header
from hemofmu.codegen.variables import FmiVariable, offsets, variable_table
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import UNITS

GUID = "{00000000-0000-0000-0000-000000000001}"
AWKWARD = 'a "quoted" <tag> & more'  # must survive XML escaping


@pytest.fixture(scope="module")
def pump() -> Model:
    return load_model("polvad", folder=UNITS)


@pytest.fixture(scope="module")
def table(pump: Model) -> list[FmiVariable]:
    return variable_table(pump.dae, pump.parameters, {})


@pytest.fixture(scope="module")
def description(table: list[FmiVariable],
                tmp_path_factory: pytest.TempPathFactory) -> ModelDescription:
    path = tmp_path_factory.mktemp("render") / "modelDescription.xml"
    path.write_text(model_description(table, "hm_pump", GUID, AWKWARD, ("cs", "me"), 3))
    return read_model_description(str(path), validate=True)


def test_every_variable_is_read_back_as_rendered(table: list[FmiVariable],
                                                 description: ModelDescription) -> None:
    read = description.modelVariables
    assert [v.name for v in read] == [v.name for v in table]
    for rendered, back in zip(table, read, strict=True):
        assert back.valueReference == rendered.vr
        assert (back.causality, back.variability) == (rendered.causality, rendered.variability)
        assert (back.unit or "") == rendered.unit
        assert back.description == rendered.description
        if rendered.start is not None:
            assert float(back.start) == rendered.start
        if math.isfinite(rendered.maximum):
            assert float(back.max) == rendered.maximum


def test_header_attributes_and_model_structure(table: list[FmiVariable],
                                               description: ModelDescription) -> None:
    assert description.guid == GUID and description.description == AWKWARD
    assert description.numberOfEventIndicators == 3
    assert description.coSimulation.modelIdentifier == "hm_pump"
    assert description.modelExchange.modelIdentifier == "hm_pump"
    outputs = [v.name for v in table if v.kind == "output"]
    assert [u.variable.name for u in description.outputs] == outputs
    states = [v.name for v in table if v.kind == "state"]
    assert [u.variable.name for u in description.derivatives] == [f"der({s})" for s in states]
    assert [u.variable.derivative.name for u in description.derivatives] == states


def test_co_simulation_only_has_no_model_exchange(table: list[FmiVariable],
                                                  tmp_path: Path) -> None:
    path = tmp_path / "modelDescription.xml"
    path.write_text(model_description(table, "hm_pump", GUID, "", ("cs",), 0))
    read = read_model_description(str(path))
    assert read.modelExchange is None and read.coSimulation is not None


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_the_header_compiles_and_holds_the_table(pump: Model, table: list[FmiVariable],
                                                 tmp_path: Path) -> None:
    sizes = {"nx": len(pump.dae.x_names), "np": len(pump.dae.p_names)}
    unbounded = [replace(table[0], maximum=math.inf), *table[1:]]  # renders as INFINITY
    (tmp_path / "hm_model.h").write_text(model_header(
        unbounded, sizes, GUID, ("cs",), (0.1, 0.5, 1.0), ('a "quoted" rule',), ("z1", "z2")))
    (tmp_path / "probe.c").write_text(
        '#include <stdio.h>\n#include "hm_model.h"\n'
        "int main(void) {\n"
        '  printf("%d %d %d %d %d %d\\n", HM_VR_P, HM_VR_U, HM_VR_Y, HM_VR_X, HM_VR_END, HM_NX);\n'
        '  printf("%s %s %d %d\\n", HM_GUID, HM_ALGEBRAICS, HM_HAS_CS, HM_HAS_ME);\n'
        "  int n = sizeof HM_P_START / sizeof HM_P_START[0];\n"
        '  printf("%d %.17g %.17g\\n", n, HM_P_START[0], HM_P_MAX[0]);\n'
        '  printf("%s|%s\\n", HM_VR_NAMES[HM_VR_X], HM_CONSTRAINT_MSGS[0]);\n'
        "  return 0;\n}\n")
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-o", "probe", "probe.c", "-lm"],
                   cwd=tmp_path, check=True)
    lines = subprocess.run([tmp_path / "probe"], capture_output=True, text=True,
                           check=True).stdout.splitlines()
    first = offsets(table)
    assert lines[0].split() == [str(first[k]) for k in ("parameter", "input", "output",
                                                        "state", "end")] + [str(sizes["nx"])]
    assert lines[1] == f"{GUID} z1, z2 1 0"
    parameter = table[0]
    count, start, maximum = lines[2].split()
    assert int(count) == len(pump.dae.p_names)
    assert float(start) == parameter.start
    assert float(maximum) == math.inf
    assert lines[3] == f"{table[first['state']].name}|a 'quoted' rule"
