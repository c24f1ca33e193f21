"""The switching rule is the same in the C runtime (hm_modes.c hm_consistent_modes) and the
reference solver (solve/reference.py ReferenceSolver.consistent_modes), on every guard
pattern of a model with two modes, NaN guards included (both fail, naming the same mode).

Both are run, unchanged, on a table-driven model: the guards are a table of values by mode
pattern, so that each toggle sees new guards, as a valve's flow does after it opens. The C
file is compiled against the headers generated for a real model, with the mode count set to
two, no algebraics and no latches, and a table lookup in place of the generated hm_guard.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import re
import subprocess
import types

import casadi as ca
import numpy as np
import pytest

from hemofmu.codegen.build import CFLAGS, write_sources
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.solve.reference import ReferenceSolver, SimulationError

MODES = 2
PATTERNS = 2 ** MODES  # mode vectors; pattern k has m_i = bit i of k

HARNESS = r"""
#include <string.h>
#include "hm_solver_internal.h"

static const double *table;  /* the guards of mode pattern k: table[k * HM_NM + i] */

int hm_guard(const double **arg, double **res, long long int *iw, double *w, int mem) {
    int pattern = 0;
    for (int i = 0; i < HM_NM; i++) pattern |= (arg[HM_ARG_GUARD_M][i] != 0.0) << i;
    for (int i = 0; i < HM_NM; i++) res[HM_RES_GUARD_G][i] = table[pattern * HM_NM + i];
    return 0;
}

int hm_latch(const double **arg, double **res, long long int *iw, double *w, int mem) {
    return 0;
}

int hm_solve_z(hm_instance *inst) { return HM_OK; }

/* hm_consistent_modes from modes m (overwritten with the result) on the guard table; its
 * message (HM_MSG bytes) in msg */
__attribute__((visibility("default"))) int consistent(const double *guards, double *m,
                                                      char *msg) {
    static hm_instance inst;
    memset(&inst, 0, sizeof inst);
    table = guards;
    memcpy(inst.d.m, m, sizeof inst.d.m);
    int status = hm_consistent_modes(&inst);
    memcpy(m, inst.d.m, sizeof inst.d.m);
    memcpy(msg, inst.msg, sizeof inst.msg);
    return status;
}
"""

SIZES = f"""#include "hm_model_generated.h"
#undef HM_NM
#define HM_NM {MODES}
#undef HM_NZ
#define HM_NZ 0
#undef HM_ND
#define HM_ND 0
"""


MESSAGE_BYTES = 512  # HM_MSG in hm_runtime.h
NAN_GUARD = re.compile(r"the guard of mode (\S+) is NaN")


@pytest.fixture(scope="module")
def mode_names() -> tuple[str, ...]:
    """The first MODES mode names of the model whose headers the harness uses."""
    return load_model("coronary", folder=UNITS).dae.m_names[:MODES]


@pytest.fixture(scope="module")
def runtime_rule(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    """hm_modes.c compiled with the harness: consistent(guards, m) -> HM_OK or HM_FAIL."""
    folder = tmp_path_factory.mktemp("switching")
    write_sources(scenario_spec(load_model("coronary", folder=UNITS)), folder)
    (folder / "hm_model.h").rename(folder / "hm_model_generated.h")
    (folder / "hm_model.h").write_text(SIZES)
    (folder / "harness.c").write_text(HARNESS)
    library = folder / "switching.so"
    subprocess.run(["gcc", *CFLAGS, "-shared", f"-I{folder}", str(folder / "harness.c"),
                    str(folder / "hm_modes.c"), "-o", str(library)], check=True)
    rule = ctypes.CDLL(str(library))
    rule.consistent.argtypes = [np.ctypeslib.ndpointer(np.float64, flags="C"),
                                np.ctypeslib.ndpointer(np.float64, flags="C"),
                                ctypes.c_char_p]
    return rule


def reference_rule(table: np.ndarray, mode_names: tuple[str, ...]) -> ReferenceSolver:
    """A ReferenceSolver whose only parts are no algebraics, the mode names and the guard
    table."""
    solver = object.__new__(ReferenceSolver)
    solver.dae = types.SimpleNamespace(z=ca.SX.sym("z", 0), m_names=mode_names)
    solver.guard_map = lambda t, x, z, u, p, m: table[int(m @ (2 ** np.arange(MODES)))]
    return solver


def both_rules(rule: ctypes.CDLL, table: np.ndarray, start: np.ndarray,
               mode_names: tuple[str, ...]) -> tuple:
    """(C modes or its failure message, reference modes or its failure message)."""
    m_c, message = start.copy(), ctypes.create_string_buffer(MESSAGE_BYTES)
    status = rule.consistent(np.ascontiguousarray(table.ravel()), m_c, message)
    c = m_c if status == 0 else message.value.decode()
    empty = np.zeros(0)
    try:
        python, _ = reference_rule(table, mode_names).consistent_modes(
            0.0, empty, empty, empty, empty, start.copy())
    except SimulationError as exc:
        python = str(exc)
    return c, python


def nan_mode(message: str) -> str | None:
    """The mode a failure message names as having a NaN guard, or None."""
    named = NAN_GUARD.search(message)
    return named.group(1) if named else None


def agree(found: tuple) -> bool:
    """Both failed alike (both for want of consistent modes, or both on the NaN guard of
    the same mode), or both found the same modes."""
    c, python = found
    if isinstance(c, str) or isinstance(python, str):
        return isinstance(c, str) and isinstance(python, str) and nan_mode(c) == nan_mode(python)
    return np.array_equal(c, python)


def outcome(found: tuple, start: np.ndarray) -> str:
    """What the C rule did: failed on a NaN guard or for want of modes, toggled or kept."""
    c = found[0]
    if isinstance(c, str):
        return "nan" if nan_mode(c) else "fail"
    return "kept" if np.array_equal(c, start) else "toggled"


@pytest.mark.parametrize(("values", "starts"), [
    ((-1.0, 0.0, 1.0), [0]),                   # every sign pattern (ties, zeros) from m = 0
    pytest.param((-1.0, 0.0, 1.0), range(1, PATTERNS), marks=pytest.mark.slow),  # the others
    ((-2.0, -1.0, 1.0), [0]),                  # which of two negatives toggles first
    ((-1.0, math.nan, 1.0), [3]),              # NaN guards, alone and beside negative ones
    pytest.param((-1.0, math.nan, 1.0), range(3), marks=pytest.mark.slow),
])
def test_c_and_reference_toggle_alike_on_every_guard_pattern(
        runtime_rule: ctypes.CDLL, mode_names: tuple[str, ...], values: tuple[float, ...],
        starts: range) -> None:
    vectors = list(itertools.product(values, repeat=MODES))
    outcomes = {"fail": 0, "toggled": 0, "kept": 0, "nan": 0}
    for rows in itertools.product(vectors, repeat=PATTERNS):
        table = np.array(rows)
        for start in starts:
            m0 = np.array([(start >> i) & 1 for i in range(MODES)], dtype=float)
            found = both_rules(runtime_rule, table, m0, mode_names)
            assert agree(found), (table.tolist(), m0, found)
            outcomes[outcome(found, m0)] += 1
    with_nan = any(math.isnan(v) for v in values)
    assert (outcomes.pop("nan") > 0) == with_nan, outcomes
    assert all(outcomes.values()), outcomes  # the patterns reach every other outcome


def test_a_nan_guard_fails_both_rules_naming_its_mode(runtime_rule: ctypes.CDLL,
                                                      mode_names: tuple[str, ...]) -> None:
    """From modes 0 the second guard is NaN beside a negative first one: neither rule
    toggles the first mode past it, both fail naming the second."""
    table = np.array([[-1.0, math.nan], [math.nan, 1.0], [1.0, 1.0], [1.0, 1.0]])
    c, python = both_rules(runtime_rule, table, np.zeros(MODES), mode_names)
    for message in (c, python):
        assert isinstance(message, str), message
        assert f"the guard of mode {mode_names[1]} is NaN" in message
