"""Leave-one-condition-out validation of the output-error candidates, among the TRAINING
conditions only: how well a candidate free-runs at a supply or load condition it was not
fitted on, the question the held-out conditions ask, answered without them.

A condition is a series' (rate, systole, load) from the conditions table. The nominal one
(the condition most training series share: the paper's dP levels) stays in every fold;
each other training condition is left out in turn: the candidates are fitted by output
error (hemofmu.vad.output_error.fit, the pipeline's estimation, from the pipeline's least
squares on the remaining training series) and scored by their mean free-run fit on every
training and verification series of the left-out condition.

Candidates (VARIANTS): the single ARX; two local models (outlet valve open or not); the
valve-state model (one local model per flow set); the valve-state model with the shut
valve's local models free of steady pressure levels (output_error.shut_valve_ties); the
valve-state model pulled towards the single ARX by RIDGE_TO_SINGLE (output_error.fit's
ridge, prior the single ARX on every rule).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
from threadpoolctl import threadpool_limits

from hemofmu.output.progress import bar, stage
from hemofmu.vad.conditions import Condition
from hemofmu.vad.identify import Setup, decimated, identify
from hemofmu.vad.measurements import Series
from hemofmu.vad.output_error import (
    FLOW,
    OPEN,
    SINGLE,
    FreeRunProblem,
    fit,
    mean_fit,
    regressor_scale,
    shut_valve_ties,
)

VARIANTS = ("single_oe", "valve_open", "valve_state", "valve_state_shut_ties",
            "valve_state_ridge_to_single")
RIDGE_TO_SINGLE = 1e-2  # pull of the valve-state model towards the single ARX


def condition_key(condition: Condition) -> tuple[float, float, str]:
    """(rate 1/min, systole fraction, load name) of a series' condition."""
    return condition.values["BPM"], condition.values["SYS"], condition.load


def condition_folds(training: list[Series], verification: list[Series],
                    conditions: dict[str, Condition]
                    ) -> list[tuple[tuple[float, float, str], list[Series], list[Series]]]:
    """(left-out condition, training series without it, its training and verification
    series) for every training condition but the nominal one (module docstring)."""
    keys = {s.name: condition_key(conditions[s.name]) for s in training + verification}
    counts = Counter(keys[s.name] for s in training)
    nominal = counts.most_common(1)[0][0]
    return [(key, [s for s in training if keys[s.name] != key],
             [s for s in training + verification if keys[s.name] == key])
            for key in sorted(counts) if key != nominal]


def fold_scores(training: list[Series], validation: list[Series], setup: Setup
                ) -> dict[str, float]:
    """Mean free-run fit % of every VARIANTS candidate on `validation`, each fitted by
    output error on `training` from the least-squares estimates of `setup`."""
    least_squares = identify(training, setup)
    data = [decimated(s, setup.factor) for s in training]
    ls_single, ls_global = least_squares["single"], least_squares["global"]
    single, _ = fit(FreeRunProblem(data, ls_single.structure, ls_single.sets, SINGLE),
                    ls_single, method="single_oe")
    tiled = replace(single, sets=ls_global.sets, method="global_oe")
    spread = float(np.std(np.concatenate([s["Q_out"] for s in data])))
    grouped = {"valve_open": (OPEN, {}), "valve_state": (FLOW, {}),
               "valve_state_shut_ties": (FLOW, {"ties": shut_valve_ties(setup.structure,
                                                                        FLOW)}),
               "valve_state_ridge_to_single": (FLOW, {
                   "prior": tiled, "ridge": RIDGE_TO_SINGLE, "spread": spread,
                   "scale": regressor_scale(data, ls_global)})}
    models = {"single_oe": single}
    for name, (groups, options) in grouped.items():
        problem = FreeRunProblem(data, setup.structure, ls_global.sets, groups)
        models[name] = fit(problem, tiled, **options)[0]
    return {name: mean_fit(models[name], validation) for name in VARIANTS}


@threadpool_limits.wrap(limits=1)
def leave_one_condition_out(training: list[Series], verification: list[Series],
                            conditions: dict[str, Condition], setup: Setup) -> dict:
    """Per left-out condition and in the mean: every candidate's fit % (module docstring)."""
    folds = condition_folds(training, verification, conditions)
    stage(f"identify: leave-one-condition-out validation ({len(folds)} folds, "
          f"{len(VARIANTS)} candidates)")
    per_fold = {}
    with bar(desc="folds", unit="fold", total=len(folds)) as counted:
        for key, fold_training, validation in folds:
            label = f"{key[0]:g} bpm, systole {key[1]:g}, load {key[2]}"
            per_fold[label] = fold_scores(fold_training, validation, setup)
            counted.update()
    return {"folds": per_fold,
            "mean": {name: float(np.mean([f[name] for f in per_fold.values()]))
                     for name in VARIANTS}}
