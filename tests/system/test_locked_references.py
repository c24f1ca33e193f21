"""Locked reference results: every index of every scenario's stored reference summary
(tests/reference/NAME.json, written by `hemofmu lock-references` from the reference solver)
is reproduced within its stated tolerance, and the docs' table is rendered from them."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.model.scenarios import scenario_names
from hemofmu.output.locked import (
    TABLE_BEGIN,
    TABLE_END,
    TABLE_PAGE,
    load_locked,
    locked_entries,
    measured_table,
    mismatches,
)
from hemofmu.run.scenario import Run, run_scenario

ROOT = Path(__file__).parents[2]
LOCKED = load_locked(ROOT / "tests" / "reference")
CLOSED_LOOP = ("normal", "lhf", "rhf", "cso")  # session fixtures; the others are `assisted`
KERNEL_ONLY = ("normal_atrial",)  # kernel session fixtures without a reference fixture


def test_every_scenario_is_locked() -> None:
    assert set(LOCKED) == set(scenario_names())


@pytest.mark.parametrize("name", sorted(LOCKED))
def test_kernel_reproduces_the_locked_summary(name: str, request: pytest.FixtureRequest,
                                              assisted: dict[str, Run]) -> None:
    run = (request.getfixturevalue(f"{name}_run") if name in CLOSED_LOOP + KERNEL_ONLY
           else assisted[name])
    assert mismatches(run.summary, LOCKED[name]) == []


# The reference solver (IDAS, rtol 1e-9) is rerun on one scenario per code path it takes; the
# kernel reproduces every scenario's lock above. Left out (seconds of IDAS in the full run of
# 18 Dec 2026, 2 loaded cores): lvad_co 69 (lvad_counter's netlist and code, pump delay 0),
# lvad_start 121 (lvad's netlist with a timed event; events are cso's path), lvad 194 (its
# pump is bivad's LVAD, and lvad_apex's, on the same asynchronous driver), rvad 53 (bivad's
# RVAD).
SAME_PATH_AS_ANOTHER = ("lvad_co", "lvad_start", "lvad", "rvad")
REFERENCE_CHECKED = sorted(set(LOCKED) - set(SAME_PATH_AS_ANOTHER))


def test_every_left_out_scenario_is_locked() -> None:
    assert set(SAME_PATH_AS_ANOTHER) < set(LOCKED)


@pytest.mark.slow
@pytest.mark.parametrize("name", REFERENCE_CHECKED)
def test_reference_solver_reproduces_the_locked_summary(name: str,
                                                        request: pytest.FixtureRequest) -> None:
    run = (request.getfixturevalue(f"{name}_reference") if name in CLOSED_LOOP
           else run_scenario(name, show_progress=False, solver="reference"))
    assert mismatches(run.summary, LOCKED[name]) == []


def test_a_deviation_beyond_the_tolerance_is_reported() -> None:
    summary = {"aortic_mean_mmhg": 91.7, "lv_ejection_fraction": 0.565,
               "periodic_steady_state": True}
    locked = locked_entries(summary)
    assert mismatches({**summary, "aortic_mean_mmhg": 91.7 * 1.004}, locked) == []
    assert mismatches({**summary, "aortic_mean_mmhg": 91.7 * 1.006}, locked) != []
    assert mismatches({**summary, "periodic_steady_state": False}, locked) != []
    assert mismatches({"aortic_mean_mmhg": 91.7}, locked) == ["lv_ejection_fraction: missing",
                                                             "periodic_steady_state: missing"]


def test_the_measured_table_is_rendered_from_the_locked_files() -> None:
    text = (ROOT / TABLE_PAGE).read_text()
    block = text[text.index(TABLE_BEGIN) + len(TABLE_BEGIN):text.index(TABLE_END)]
    assert block.strip() == measured_table(LOCKED).strip()
