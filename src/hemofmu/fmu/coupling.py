"""Two-FMU co-simulation: the circulation with LVAD flow ports and the POLVAD unit.

Each communication step (Jacobi, zero-order hold): the circulation's P_la and P_as go to
the pump as P_in and P_out, the pump's Q_in and Q_out go back as the port flows; then both
step. The monolithic closed-loop LVAD FMU, stepped on the same grid, is the reference.
Every output of each FMU is recorded (the circulation's first, then the pump's), so the
summaries hold every index group their netlists name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.run_fmu import recorded_result
from hemofmu.solve.catalogue import INDEX_GROUPS
from hemofmu.solve.indices import summarize
from hemofmu.solve.result import Result


@dataclass(frozen=True)
class Fmus:
    """The three FMUs of the comparison."""

    circulation: Path  # lhf_vad_ports unit
    pump: Path  # polvad unit
    monolithic: Path  # lvad scenario


def run_coupled(fmus: Fmus, duration: float, step: float, common_period: int) -> Result:
    """The two FMUs coupled every `step` seconds for `duration` seconds."""
    circulation, pump = FmuInstance(fmus.circulation, "circulation"), FmuInstance(fmus.pump, "pump")
    pump_outputs = [n for n in pump.outputs if n not in circulation.outputs]
    names = [*circulation.outputs, *pump_outputs]
    times, rows = [], []
    for k in range(round(duration / step) + 1):
        p_la, p_as = circulation.get(["P_la", "P_as"])
        pump.set("P_in", p_la)
        pump.set("P_out", p_as)
        q_in, q_out = pump.get(["Q_in", "Q_out"])
        circulation.set("Q_vad_inlet", -q_in)
        circulation.set("Q_vad_outlet", q_out)
        times.append(circulation.time)
        rows.append(np.concatenate([circulation.get_outputs(),
                                    pump.get(pump_outputs)]))
        if k < round(duration / step):
            circulation.step_to((k + 1) * step)
            pump.step_to((k + 1) * step)
    units = pump.units | circulation.units
    circulation.close()
    pump.close()
    result = recorded_result(np.array(times), np.array(rows), names, units, common_period)
    result.signals["V_total"] = result["V_total"] + result["V_vad"]
    return result


def run_monolithic(fmus: Fmus, duration: float, step: float, common_period: int) -> Result:
    """The closed-loop LVAD FMU stepped on the same grid."""
    runner = FmuInstance(fmus.monolithic, "monolithic")
    times, rows = [0.0], [runner.get_outputs()]
    for k in range(1, round(duration / step) + 1):
        runner.step_to(k * step)
        times.append(runner.time)
        rows.append(runner.get_outputs())
    runner.close()
    return recorded_result(np.array(times), np.array(rows), runner.outputs, runner.units,
                           common_period)


COMPARED = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg", "lv_edv_ml",
            "vad_flow_l_min", "vad_stroke_volume_ml", "total_systemic_flow_l_min",
            "coronary_flow_ml_min")


def compare(fmus: Fmus, duration: float, steps: tuple[float, ...],
            common_period: int) -> dict[str, dict]:
    """Indices of coupled runs at each communication step against the monolithic FMU."""
    reference = run_monolithic(fmus, duration, 1e-3, common_period)
    ref_summary = summarize(reference, INDEX_GROUPS)
    report: dict[str, dict] = {"monolithic": {k: ref_summary[k] for k in COMPARED}}
    window = reference.t >= duration - 12.0
    for step in steps:
        coupled = run_coupled(fmus, duration, step, common_period)
        summary = summarize(coupled, INDEX_GROUPS)
        p_as = np.interp(reference.t[window], coupled.t, coupled["P_as"])
        report[f"coupled_{step * 1000:g}ms"] = {
            **{k: summary[k] for k in COMPARED},
            "max_relative_index_difference": max(
                abs(summary[k] - ref_summary[k]) / abs(ref_summary[k]) for k in COMPARED),
            "max_P_as_difference_mmhg": float(np.max(np.abs(p_as - reference["P_as"][window]))),
            "blood_volume_drift_ml": float(coupled["V_total"][-1] - coupled["V_total"][0]),
        }
    return report
