"""Leave-one-condition-out folds: every training condition but the nominal one is left out
once, with all its series (training and verification) as the fold's validation; the
held-out series take no part."""

from __future__ import annotations

import numpy as np

from hemofmu.vad.condition_validation import condition_folds
from hemofmu.vad.conditions import read_conditions
from hemofmu.vad.identification_study import split_by_roles
from hemofmu.vad.measurements import Series
from hemofmu.vad.rig import DATA

STORED = read_conditions(DATA)


def tiny(name: str) -> Series:
    """A three-sample series named `name` (the folds look at names only)."""
    return Series(name, np.arange(3) * 2e-3, {"dP": np.full(3, 240.0)})


def test_each_non_nominal_training_condition_is_left_out_once() -> None:
    training, verification, held_out = split_by_roles([tiny(n) for n in STORED], STORED,
                                                      "conditions.toml")
    folds = condition_folds(training, verification, STORED)
    assert [key for key, _, _ in folds] == [(60.0, 0.45, "nominal"), (70.0, 0.4, "nominal"),
                                            (70.0, 0.45, "high"), (70.0, 0.5, "nominal"),
                                            (85.0, 0.45, "nominal")]
    held = {s.name for s in held_out}
    for key, fold_training, validation in folds:
        names = {s.name for s in validation}
        assert len(names) == 2 and not names & held
        assert all((c := STORED[n]).values["BPM"] == key[0] and c.values["SYS"] == key[1]
                   and c.load == key[2] for n in names)
        assert len(fold_training) == len(training) - 1
        assert not names & {s.name for s in fold_training}
        assert {"dP190", "dP240", "dP290"} <= {s.name for s in fold_training}
