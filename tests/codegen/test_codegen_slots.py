"""C and Python matched by name: the kernel functions' argument and result slots, the solver
settings and the step bounds reach the runtime from the Python tables that define them."""

from __future__ import annotations

import re

import casadi as ca
import pytest

from hemofmu.codegen.build import RUNTIME, fmu_table
from hemofmu.codegen.kernel import kernel_functions, slot_header
from hemofmu.codegen.render import model_description, model_header
from hemofmu.codegen.variables import (
    DEFAULT_STEP,
    SOLVER_SETTINGS,
    STEP_BOUNDS,
    step_bounds_error,
)
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS

DEFINE = re.compile(r"^#define (\S+) (.+)$", re.MULTILINE)


@pytest.fixture(scope="module")
def functions() -> list[ca.Function]:
    return kernel_functions(load_model("coronary", folder=UNITS).dae)


def test_the_runtime_fills_no_slot_by_position() -> None:
    sources = sorted(RUNTIME.glob("*.[ch]"))
    bare = [f"{path.name}: {match.group(0)}" for path in sources
            for match in re.finditer(r"\b(arg|res)\[\d", path.read_text())]
    assert sources and not bare


def test_every_input_and_output_has_its_slot(functions: list[ca.Function]) -> None:
    defines = dict(DEFINE.findall(slot_header(functions)))
    for f in functions:
        stem = f.name().removeprefix("hm_").upper()
        for kind, names in (("ARG", f.name_in()), ("RES", f.name_out())):
            for k, name in enumerate(names):
                assert defines.pop(f"HM_{kind}_{stem}_{name.upper()}") == str(k)
    layout = {"HM_ARG_MODEL_" + n.upper(): str(k)
              for k, n in enumerate(["t", "x", "z", "u", "p", "m", "d", "m_prev"])}
    layout |= {"HM_ARG_STAGES_" + n.upper(): str(k)
               for k, n in enumerate(["w", "t0", "h", "x0", "u", "p", "m"])}
    assert defines == layout


def test_a_function_out_of_its_layout_is_refused(functions: list[ca.Function]) -> None:
    dae = next(f for f in functions if f.name() == "hm_dae")
    inputs = dae.mx_in()
    swapped = ca.Function("hm_dae", [inputs[1], inputs[0], *inputs[2:]], dae.call(inputs),
                          ["x", "t", "z", "u", "p", "m"], dae.name_out())
    with pytest.raises(ValueError, match="hm_dae"):
        slot_header([swapped if f.name() == "hm_dae" else f for f in functions])


def test_solver_settings_and_step_bounds_come_from_the_table() -> None:
    spec = scenario_spec(load_model("coronary", folder=UNITS))
    table = fmu_table(spec)
    header = model_header(table, {}, "{guid}", spec.fmi_types, (1.0,), (), ())
    vr = {v.name: v.vr for v in table}
    defines = dict(DEFINE.findall(header))
    assert defines["HM_SOLVER_SETTINGS(X)"] == " ".join(
        f"X({s.field}, {vr[s.name]}, {s.start!r})" for s in SOLVER_SETTINGS)
    assert (defines["HM_VR_BOUND_LOW"], defines["HM_VR_BOUND_HIGH"]) == \
        tuple(str(vr[name]) for name in STEP_BOUNDS)
    xml = model_description(table, "k", "{guid}", "", spec.fmi_types, 0)
    assert f'stepSize="{DEFAULT_STEP}"' in xml
    assert step_bounds_error({}) is None
    assert STEP_BOUNDS[1] in step_bounds_error({STEP_BOUNDS[0]: 2 * DEFAULT_STEP})
