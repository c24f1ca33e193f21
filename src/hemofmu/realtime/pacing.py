"""Pacing a loop against the monotonic clock: absolute deadlines, a stop on SIGINT/SIGTERM,
the garbage collector out of the way.

Period k starts at start_ns + k * period_ns (never "sleep one period after the last one",
which accumulates every overshoot). A period that overruns is not skipped: the next one starts
at once and the loop catches up if it can; the overrun is recorded as lateness.

The garbage collector is frozen (every object alive before the loop moves to the permanent
generation, so a later collection does not traverse them) and disabled while the loop runs:
the loop creates no reference cycles (its arrays are freed by reference counting), so no
collection pause can fall into a period. It is re-enabled afterwards.
"""

from __future__ import annotations

import gc
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager


class StopFlag:
    """Set by SIGINT or SIGTERM while `installed` (main thread only), or by `set`."""

    def __init__(self) -> None:
        self.stopped = False
        self.signal_name = ""

    def set(self, reason: str = "stop requested") -> None:
        """Ask the loop to stop at the end of its current period."""
        self.stopped, self.signal_name = True, reason

    def _handle(self, number: int, frame: object) -> None:
        self.set(signal.Signals(number).name)

    @contextmanager
    def installed(self) -> Iterator[StopFlag]:
        """Handle SIGINT and SIGTERM by setting the flag (in the main thread; elsewhere the
        handlers cannot be installed and only `set` stops the loop)."""
        with stop_signals_to(self._handle):
            yield self


@contextmanager
def stop_signals_to(handler: Callable[[int, object], None]) -> Iterator[None]:
    """SIGINT and SIGTERM go to `handler` inside the block and the handlers found are put
    back after it; outside the main thread (where none can be installed) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, found in previous.items():
            signal.signal(number, found)


@contextmanager
def collector_paused() -> Iterator[None]:
    """gc frozen and disabled inside the block, re-enabled (and unfrozen) after it."""
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


class Pacer:
    """Absolute deadlines every `period_ns` from the first call of `start`."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.start_ns = 0

    def start(self) -> int:
        """Fix period 0's start at now; returns it (monotonic ns)."""
        self.start_ns = time.monotonic_ns()
        return self.start_ns

    def scheduled(self, k: int) -> int:
        """The scheduled start of period k (monotonic ns)."""
        return self.start_ns + k * self.period_ns

    def wait_for(self, k: int) -> int:
        """Sleep until period k's scheduled start (at once if it has passed); returns the
        wake time (monotonic ns)."""
        remaining = self.scheduled(k) - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining * 1e-9)
        return time.monotonic_ns()


def fifo_priority(priority: int) -> str:
    """Ask for SCHED_FIFO at `priority` for this process (0: leave the normal scheduler);
    the scheduler it then runs under."""
    if priority <= 0:
        return "SCHED_OTHER"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return "SCHED_OTHER (SCHED_FIFO refused)"
    return "SCHED_FIFO"
