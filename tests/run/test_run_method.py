"""The run stage's method value (hemofmu.run.method) and the Result built from recorded rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.run.method import RunMethod
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import LoopOutcome


@pytest.mark.parametrize(("solver", "steady", "duration", "expected"), [
    (None, "beats", None, RunMethod("kernel", "beats")),
    (None, "beats", 5.0, RunMethod("kernel", "beats")),
    ("reference", "beats", 5.0, RunMethod("reference", "beats")),
    (None, "shooting", None, RunMethod("reference", "shooting")),
    ("reference", "shooting", None, RunMethod("reference", "shooting")),
])
def test_flags_give_a_method(solver: str | None, steady: str, duration: float | None,
                             expected: RunMethod) -> None:
    assert RunMethod.from_flags(solver, steady, duration) == expected


@pytest.mark.parametrize(("solver", "steady", "duration", "flag"), [
    (None, "newton", None, "--steady"),
    ("kernel", "shooting", None, "--steady"),
    (None, "shooting", 5.0, "--steady"),
    ("idas", "beats", None, "--solver"),
])
def test_bad_flags_name_the_flag(solver: str | None, steady: str, duration: float | None,
                                 flag: str) -> None:
    with pytest.raises(InputError) as info:
        RunMethod.from_flags(solver, steady, duration)
    assert info.value.source == flag


def test_solver_settings_belong_to_the_kernel() -> None:
    RunMethod("kernel").check_solver_settings({"solver.step_max": 1e-3})
    RunMethod("reference").check_solver_settings({})
    with pytest.raises(InputError) as info:
        RunMethod("reference").check_solver_settings({"solver.step_max": 1e-3})
    assert (info.value.source, info.value.key) == ("--set", "solver.step_max")


def test_result_from_rows_keeps_names_units_and_run_facts() -> None:
    outcome = LoopOutcome([0.0, 0.8], True, 2e-4, 3, [(0.5, "HR", 90.0)])
    rows = [[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]]
    result = Result.from_rows([0.0, 0.4, 0.8], rows, ["P_la", "V_lv"], {"P_la": "mmHg"},
                              outcome, events_located=4)
    assert np.array_equal(result.t, [0.0, 0.4, 0.8])
    assert np.array_equal(result["V_lv"], [10.0, 20.0, 30.0])
    assert result.units == {"P_la": "mmHg", "V_lv": ""}
    assert (result.beat_starts, result.periodic_steady_state, result.periodic_change,
            result.events_located, result.parameter_events, result.common_period_beats) == (
        [0.0, 0.8], True, 2e-4, 4, [(0.5, "HR", 90.0)], 3)
    with pytest.raises(ValueError):
        Result.from_rows([0.0], [[1.0]], ["P_la", "V_lv"], {}, LoopOutcome([0.0], False,
                                                                           math.nan, 1))
