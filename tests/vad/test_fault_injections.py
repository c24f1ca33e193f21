"""The injection design: every class injected, the stated sizes, and time to detection in
pump beats."""

from __future__ import annotations

import math

import pytest

from hemofmu.vad.fault_injections import (
    CLASSES,
    beats_between,
    detection_beats,
    injections,
)


def test_every_class_is_injected_on_pressure_and_flow() -> None:
    design = injections(12.0)
    for kind in CLASSES:
        assert {i.fault.channel for i in design if i.fault.kind == kind} >= {"P_drv", "Q_drv"}
    assert all(i.fault.start == 12.0 for i in design)
    with pytest.raises(ValueError, match="bogus"):
        injections(1.0, ("bogus",))


def test_a_drift_exceeds_its_stated_size_at_size_over_rate() -> None:
    drifts = [i for i in injections(10.0, ("drift",))]
    pressure = next(i for i in drifts if i.fault.channel == "P_drv" and i.fault.rate > 0)
    assert pressure.size == 5.0
    assert pressure.exceeds_at == pytest.approx(10.0 + 5.0 / pressure.fault.rate * 60.0)
    stuck = injections(10.0, ("stuck",))[0]
    assert stuck.exceeds_at == 10.0 and "stuck" in stuck.label


def test_beats_are_counted_by_the_onsets_between() -> None:
    onsets = [1.0, 2.0, 3.0, 4.0]
    assert beats_between(1.5, 3.5, onsets, 1.0) == pytest.approx(2.0)
    assert beats_between(1.2, 1.7, onsets, 1.0) == pytest.approx(0.5)
    assert beats_between(3.0, 2.0, onsets, 1.0) == 0.0
    never = injections(0.0, ("stuck",))[0]
    assert detection_beats(never, math.nan, onsets, 1.0) == math.inf
