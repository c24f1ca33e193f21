"""The per-period record of a paced run: one preallocated float64 table, written in place by
the loop (no allocation, no I/O, no lock: it never blocks) and saved after the run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

TIMING_COLUMNS = (
    "t",  # simulation time at the end of the period's step, s
    "wake_lateness_ns",  # wake-up minus the period's scheduled start
    "compute_ns",  # receive + step + send, from wake-up
    "sent_ns",  # when the period's DATA left, from the run's start
    "missed",  # 1: step and send finished after the next period's scheduled start
    "fresh",  # 1: a sample answering the previous period was used; 0: the last value held
    "echo",  # the patient sequence the used sample answered (-1: none yet)
    "round_trip_ns",  # the used sample's arrival minus the send of the period it answers
    "safe_state",  # 1: the watchdog had tripped, the declared safe inputs were used
    "step_ns",  # the fmi2DoStep alone
    "refresh_ns",  # the C runner's split=1: the new inputs' refresh timed apart (else nan)
    "bound_hits",  # the kernel's solver.realtime_bound_hits after the step (C runner)
    "cpu_ns",  # the compute's CPU time in its thread: without the time others were run
)


class PeriodRecord:
    """Rows of TIMING_COLUMNS, then the values sent, then the values received, per period."""

    def __init__(self, periods: int, sent: list[str], received: list[str]) -> None:
        self.columns = [*TIMING_COLUMNS, *(f"sent.{n}" for n in sent),
                        *(f"received.{n}" for n in received)]
        self.table = np.full((periods, len(self.columns)), np.nan)
        self.index = {name: i for i, name in enumerate(self.columns)}
        self.sent_slice = slice(len(TIMING_COLUMNS), len(TIMING_COLUMNS) + len(sent))
        self.received_slice = slice(self.sent_slice.stop, len(self.columns))
        self.rows = 0  # rows filled

    def column(self, name: str) -> np.ndarray:
        """The filled part of one column."""
        return self.table[:self.rows, self.index[name]]

    def save_csv(self, path: Path) -> Path:
        """The filled rows as CSV with a header line."""
        np.savetxt(path, self.table[:self.rows], delimiter=",", header=",".join(self.columns),
                   comments="", fmt="%.17g")
        return path

    def timing_summary(self) -> dict[str, float]:
        """Percentiles of compute time, wake lateness and round trip (us), the kernel's
        real-time bound hits (C runner), deadline misses per 1e5."""
        summary: dict[str, float] = {"periods": self.rows}
        for name in ("compute_ns", "cpu_ns", "step_ns", "wake_lateness_ns", "round_trip_ns"):
            values = self.column(name)
            values = values[np.isfinite(values)] / 1e3
            for label, q in (("p50", 50), ("p99", 99), ("p99.9", 99.9), ("max", 100)):
                key = f"{name.removesuffix('_ns')}_{label}_us"
                summary[key] = float(np.percentile(values, q)) if values.size else float("nan")
        hits = self.column("bound_hits")
        hits = hits[np.isfinite(hits)]
        summary["kernel_bound_hits"] = float(hits[-1]) if hits.size else float("nan")
        misses = float(np.nansum(self.column("missed")))
        summary["missed_per_1e5"] = misses / max(self.rows, 1) * 1e5
        return summary
