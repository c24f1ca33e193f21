"""The catalogue of summary indices: what each index is, written once.

One `IndexRecord` per summary.json key - its label, its unit (data, not a key suffix), the
index group a netlist names to have it, the signals (netlist symbols) it reads, the
statistic, whether it is taken per beat or over the averaging window, whether its exact
derivative exists (a smooth statistic, or a volume read at a located valve closure), the
absolute floor of its locked tolerance and how it is shown. The summary (solve/indices.py),
the locked references (output/locked.py), the sensitivity study and the calibration targets
(studies/), the CLI's table and the demo report all read these records.

A new index is one entry in INDICES (worked example: docs/architecture/add-index.md, and
the test test_a_new_index_is_one_catalogue_entry); a new unit one row of UNITS. Signals are the
netlists' business: a netlist's [outputs] are the columns of timeseries.csv and its [plots]
the panels of a run's figures.
"""

from __future__ import annotations

from dataclasses import dataclass

from hemofmu.solve.beat_statistics import (
    DIASTOLIC_FRACTION,
    EJECTION_FRACTION,
    FLOW_L_MIN,
    FLOW_ML_MIN,
    MAXIMUM,
    MEAN,
    MINIMUM,
    PER_PUMP_BEAT_MAX,
    PUMP_STROKE_VOLUME,
    RATE,
    TOTAL_FLOW_L_MIN,
    VOLUME,
    Statistic,
)

HEART_PHASE = "phi_heart"  # the netlist symbol (an output, so an FMI variable) of the heart's
#   beat clock dae.heart_phase: what a master records to find the beats
RUN = "run"  # the group of the facts every summary holds (heart rate, blood volume, ...)
INDEX_GROUPS = ("heart", "coronary", "pump")  # the groups a netlist's `indices` may name
LOCK_RTOL = 5e-3  # relative tolerance of every locked index
CLI_TABLE, REPORT = "cli", "report"  # the tables an index may be shown in: the table
#   `hemofmu simulate` prints, and the demo report's table of every scenario
BOTH, IN_REPORT = (CLI_TABLE, REPORT), (REPORT,)
# unit -> (absolute floor of the locked tolerance, format of a value in tables)
UNITS = {"mmHg": (0.05, ".1f"), "ml/s": (0.05, ".2f"), "ml/min": (0.5, ".1f"),
         "L/min": (0.005, ".2f"), "ml": (0.1, ".1f"), "1/min": (0.01, ".1f"),
         "1": (2e-3, ".3f")}


@dataclass(frozen=True)
class IndexRecord:
    """One summary index: key (as in summary.json), label and unit, where it comes from."""

    key: str
    label: str
    unit: str  # a key of UNITS ("1": dimensionless); "" for a yes/no or a count
    group: str  # an INDEX_GROUPS name, or RUN
    signals: tuple[str, ...] = ()  # the netlist symbols the statistic reads, in order
    statistic: Statistic | None = None  # None: a fact summarize takes from the run
    over_window: bool = False  # the statistic over the whole averaging window, not per beat
    valve_closure: tuple[str | None, str | None] | None = None  # mode symbols of the valves
    #   closing at end-diastole and end-systole: the index is the volume signals[0] there
    #   (EDV, ESV) or (EDV - ESV) / EDV, exactly differentiable
    atol: float | None = None  # absolute floor of the locked tolerance; None: by unit
    locked: bool = True  # False: a property of the solver, not of the model
    fmt: str | None = None  # format of a value; None: by unit
    shown: tuple[str, ...] = ()  # the tables it is a row of (CLI_TABLE, REPORT), in
    #   catalogue order

    @property
    def differentiable(self) -> bool:
        """Its exact parameter sensitivity is computed (hemofmu.studies)."""
        return self.valve_closure is not None or bool(self.statistic and
                                                      self.statistic.smooth)

    @property
    def lock_atol(self) -> float:
        """The absolute floor of the locked tolerance, in the index's unit."""
        return self.atol if self.atol is not None else UNITS[self.unit][0]

    @property
    def heading(self) -> str:
        """The label with its unit, as a table shows it ("aortic mean, mmHg")."""
        return f"{self.label}, {self.unit}" if self.unit not in ("", "1") else self.label

    def format(self, value: float | bool | int | str) -> str:
        """A value as a table shows it: the unit's decimals, yes/no, counts as integers."""
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, float):
            return f"{value:{self.fmt or UNITS.get(self.unit, (0, '.3g'))[1]}}"
        return str(value)


def _heart(key: str, label: str, unit: str, signal: str, statistic: Statistic,
           closure: tuple[str | None, str | None] | None = None,
           shown: tuple[str, ...] = ()) -> IndexRecord:
    return IndexRecord(key, label, unit, "heart", (signal,), statistic, valve_closure=closure,
                       shown=shown)


INDICES: tuple[IndexRecord, ...] = (
    IndexRecord("heart_rate_bpm", "heart rate", "1/min", RUN, (), RATE),
    _heart("cardiac_output_l_min", "cardiac output", "L/min", "Q_ao", FLOW_L_MIN, shown=BOTH),
    _heart("stroke_volume_ml", "stroke volume", "ml", "Q_ao", VOLUME),
    _heart("lv_ejection_fraction", "LV ejection fraction", "1", "V_lv", EJECTION_FRACTION,
           ("open_mi", "open_ao"), shown=BOTH),
    _heart("lv_edv_ml", "LV end-diastolic volume", "ml", "V_lv", MAXIMUM, ("open_mi", None),
           shown=IN_REPORT),
    _heart("lv_esv_ml", "LV end-systolic volume", "ml", "V_lv", MINIMUM, (None, "open_ao")),
    _heart("lv_peak_pressure_mmhg", "LV peak pressure", "mmHg", "P_lv", MAXIMUM, shown=IN_REPORT),
    _heart("rv_ejection_fraction", "RV ejection fraction", "1", "V_rv", EJECTION_FRACTION,
           ("open_tr", "open_pu"), shown=IN_REPORT),
    _heart("rv_output_l_min", "RV output", "L/min", "Q_pu", FLOW_L_MIN),
    _heart("aortic_systolic_mmhg", "aortic systolic", "mmHg", "P_as", MAXIMUM, shown=BOTH),
    _heart("aortic_diastolic_mmhg", "aortic diastolic", "mmHg", "P_as", MINIMUM, shown=BOTH),
    _heart("aortic_mean_mmhg", "aortic mean", "mmHg", "P_as", MEAN, shown=BOTH),
    _heart("la_mean_mmhg", "left atrial mean", "mmHg", "P_la", MEAN, shown=BOTH),
    _heart("ra_mean_mmhg", "right atrial mean", "mmHg", "P_ra", MEAN, shown=BOTH),
    _heart("pa_systolic_mmhg", "pulmonary arterial systolic", "mmHg", "P_ap", MAXIMUM, shown=BOTH),
    _heart("pa_diastolic_mmhg", "pulmonary arterial diastolic", "mmHg", "P_ap", MINIMUM,
           shown=BOTH),
    _heart("pa_mean_mmhg", "pulmonary arterial mean", "mmHg", "P_ap", MEAN, shown=IN_REPORT),
    IndexRecord("coronary_flow_ml_min", "coronary flow", "ml/min", "coronary", ("Q_art",),
                FLOW_ML_MIN, shown=IN_REPORT),
    IndexRecord("coronary_diastolic_fraction", "coronary flow share in diastole", "1",
                "coronary", ("Q_art", "P_lv", "P_la", "Q_ao"), DIASTOLIC_FRACTION, shown=IN_REPORT),
    IndexRecord("coronary_venous_mean_mmhg", "coronary venous mean", "mmHg", "coronary",
                ("P_ven",), MEAN, shown=IN_REPORT),
    IndexRecord("coronary_venous_max_mmhg", "coronary venous maximum", "mmHg", "coronary",
                ("P_ven",), MAXIMUM, shown=IN_REPORT),
    IndexRecord("capillary_to_vein_min_ml_s", "coronary capillary-to-vein flow, minimum",
                "ml/s", "coronary", ("Q_cv",), MINIMUM, shown=IN_REPORT),
    IndexRecord("vad_flow_l_min", "pump flow", "L/min", "pump", ("Q_out",), FLOW_L_MIN, True,
                shown=IN_REPORT),
    IndexRecord("vad_stroke_volume_ml", "pump stroke volume", "ml", "pump",
                ("Q_out", "phi_vad"), PUMP_STROKE_VOLUME, True, shown=IN_REPORT),
    IndexRecord("vad_fill_fraction", "pump fill fraction (largest per pump beat)", "1",
                "pump", ("fill_vad", "phi_vad"), PER_PUMP_BEAT_MAX, True, shown=IN_REPORT),
    IndexRecord("vad_full_fill_beat_fraction", "pump beats with full fill", "1", "pump",
                ("full_fill_vad", "phi_vad"), PER_PUMP_BEAT_MAX, True, shown=IN_REPORT),
    IndexRecord("vad_full_empty_beat_fraction", "pump beats with full empty", "1", "pump",
                ("full_empty_vad", "phi_vad"), PER_PUMP_BEAT_MAX, True, shown=IN_REPORT),
    IndexRecord("total_systemic_flow_l_min", "total systemic flow", "L/min", "coronary",
                ("Q_sa", "Q_art"), TOTAL_FLOW_L_MIN, True, shown=IN_REPORT),
    IndexRecord("blood_volume_ml", "blood volume", "ml", RUN, ("V_total",)),
    IndexRecord("blood_volume_drift_ml", "blood volume drift", "ml", RUN, ("V_total",),
                atol=1e-6, fmt=".1e", shown=BOTH),
    IndexRecord("periodic_steady_state", "periodic steady state", "", RUN, shown=IN_REPORT),
    IndexRecord("periodic_change", "change over the last beat (relative)", "1", RUN,
                locked=False, fmt=".1e"),
    IndexRecord("beats_simulated", "beats simulated", "", RUN, locked=False, shown=IN_REPORT),
    IndexRecord("beats_averaged", "beats averaged", "", RUN, locked=False),
    IndexRecord("mode_events_located", "mode events located", "", RUN, locked=False),
)
CATALOGUE: dict[str, IndexRecord] = {record.key: record for record in INDICES}


def index_record(key: str) -> IndexRecord:
    """The record of a summary index; an unknown key is a KeyError naming it."""
    try:
        return CATALOGUE[key]
    except KeyError:
        raise KeyError(f"{key!r} is not in the index catalogue (hemofmu.solve.catalogue)") \
            from None


def shown_in(table: str) -> list[IndexRecord]:
    """The rows of a table (CLI_TABLE, REPORT), in catalogue order."""
    return [r for r in INDICES if table in r.shown]


def statistic_indices(groups: tuple[str, ...] = (RUN, *INDEX_GROUPS)) -> list[IndexRecord]:
    """The indices computed by a statistic (what a study may ask for) in `groups`."""
    return [r for r in INDICES if r.statistic is not None and r.group in groups]


def group_signals(group: str) -> set[str]:
    """The symbols the statistics of an index group read."""
    return {name for r in statistic_indices((group,)) for name in r.signals}
