"""What a long command shows while it runs: stage lines and bars on stderr, or nothing.

Stage lines go to the `hemofmu` logger, so a library caller sees them only if it shows that
logger; the CLI shows them on stderr (`hemofmu: ...`) unless --quiet. Bars are tqdm's, drawn
only when stderr is a terminal (tqdm's own test) and never under --quiet: a pipe or a CI log
gets the few stage lines and no bar updates. Nothing here changes a result.

In the output stage (it imports only the standard library and tqdm), before every stage that
runs long (run, studies, vad, demo) and the CLI.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable, Iterable

from tqdm import tqdm

LOGGER = logging.getLogger("hemofmu")
_SETTINGS = {"bars": True}


class Interrupted(Exception):
    """A long command stopped by the user (Ctrl-C); the message says what was kept."""


class _AboveBars(logging.Handler):
    """Each record as one line on the current sys.stderr, written above any running bar."""

    def emit(self, record: logging.LogRecord) -> None:
        tqdm.write(self.format(record), file=sys.stderr)


def configure(quiet: bool) -> None:
    """The CLI's choice: stage lines on stderr and bars on a terminal, or (quiet) neither."""
    _SETTINGS["bars"] = not quiet
    for handler in [h for h in LOGGER.handlers if isinstance(h, _AboveBars)]:
        LOGGER.removeHandler(handler)
    if not quiet:
        handler = _AboveBars()
        handler.setFormatter(logging.Formatter("hemofmu: %(message)s"))
        LOGGER.addHandler(handler)
        LOGGER.setLevel(logging.INFO)


def stage(message: str) -> None:
    """Announce what a long command does now (one line)."""
    LOGGER.info(message)


def stages(title: str, total: int) -> Callable[[str], None]:
    """A function announcing the next of `total` stages of `title`, with the seconds since
    this call: `title [k/total] what (at 12 s)`."""
    started, done = time.perf_counter(), [0]

    def announce(what: str) -> None:
        done[0] += 1
        stage(f"{title} [{done[0]}/{total}] {what} "
              f"(at {time.perf_counter() - started:.0f} s)")
    return announce


def bar(iterable: Iterable | None = None, total: float | None = None, desc: str = "",
        unit: str = "it", enabled: bool = True) -> tqdm:
    """A tqdm bar on stderr that vanishes when done; drawn only on a terminal, when
    `enabled` and not --quiet."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=False, file=sys.stderr,
                disable=None if enabled and _SETTINGS["bars"] else True)
