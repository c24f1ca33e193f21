"""Per-pump-beat indices of a pneumatic pump, latched at each pump-beat boundary.

    driver.systole ──┐  inflow.open ──┐  outflow.open ──┐   chamber rooms, outflow.q
                     ▼                ▼                 ▼
                   [ PumpBeatMonitor ] ──▶ full fill / full empty flags, their times,
                                           stroke volume of the last completed pump beat

A pump beat runs from one onset of the driver's systole to the next (ejection, then
filling). During the beat the monitor notes whether, and when, the outflow valve closed at
the full-empty stop and the inflow valve at the full-fill stop (room to the stop within
FULL_MARGIN); at the next systole onset it latches both flags, the time from systole onset
to full empty and from diastole onset to full fill (the whole systole or diastole when the
stop was not reached), and the volume ejected through the outflow cannula during the beat.
These are what a pump controller samples once per beat (the clinical rule for pneumatic
pumps: fill fully and empty fully on every beat; drivers detect it from the membrane).

    d(ejected)/dt = Q_out                                         (volume counter, ml)
    at the first outflow closing at the stop in the beat:  emptied := 1, empty_time := t - t_sys
    at the first inflow closing at the stop in the beat:   filled := 1, fill_time := t - t_dia
    at diastole onset:  t_dia := t
    at systole onset:   full_empty_beat := emptied, full_fill_beat := filled,
                        eject_time_beat := empty_time if emptied else t_dia - t_sys,
                        fill_time_beat := fill_time if filled else t - t_dia,
                        stroke_volume_beat := ejected - ejected at the last onset,
                        onsets += 1, t_sys := t, emptied := filled := 0

Signal inputs: `systole`, `inflow_open`, `outflow_open` (modes, 0/1), `fill_room`,
`empty_room` (ml), `outflow` (ml/s). No parameters.
"""

from __future__ import annotations

import casadi as ca

from hemofmu.components.base import Component, Scope

FULL_MARGIN = 0.5  # ml, how close to an end stop counts as full fill / full empty


class PumpBeatMonitor(Component):
    """Full fill, full empty, their timing and the stroke volume per pump beat (module doc)."""

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        systole = c.signal_in("systole", "1")
        ejected = c.state("ejected", "ml", 0.0, "volume ejected through the outflow so far",
                          periodic=False)
        c.der(ejected, c.signal_in("outflow", "ml/s"))
        at_onset = c.latch("ejected_at_onset", "ml", 0.0, "`ejected` at the last onset")
        count = c.latch("onsets", "1", 0.0, "pump systole onsets since the start (a run that "
                        "starts at an onset counts that one)")
        stroke = c.latch("stroke_volume_beat", "ml", 0.0,
                         "volume ejected in the last completed pump beat")
        t_sys = c.latch("systole_onset", "s", 0.0, "time of the last systole onset")
        t_dia = c.latch("diastole_onset", "s", 0.0, "time of the last diastole onset")
        c.on(1.0 - systole, t_dia, c.time)
        phases = (("outflow_open", "empty_room", "emptied", "empty", "eject", t_sys,
                   t_dia - t_sys),
                  ("inflow_open", "fill_room", "filled", "fill", "fill", t_dia, c.time - t_dia))
        for valve, room, seen_name, what, timed, phase_start, whole_phase in phases:
            seen = c.latch(seen_name, "1", 0.0, f"full {what} reached in the current beat")
            when = c.latch(f"{what}_time", "s", 0.0, f"time to full {what} in the current beat")
            flag = c.latch(f"full_{what}_beat", "1", 0.0,
                           f"full {what} reached in the last completed pump beat")
            timing = c.latch(f"{timed}_time_beat", "s", 0.0, f"time to full {what} in the "
                             "last completed beat (the whole phase if not reached)")
            first_stop = ca.logic_and(seen < 0.5, c.signal_in(room, "ml") <= FULL_MARGIN)
            closing = 1.0 - c.signal_in(valve, "1")
            c.on(closing, when, ca.if_else(first_stop, c.time - phase_start, when))
            c.on(closing, seen, ca.if_else(first_stop, 1.0, seen))
            c.on(systole, flag, seen)
            c.on(systole, timing, ca.if_else(seen > 0.5, when, whole_phase))
            c.on(systole, seen, 0.0)
            c.output(f"full_{what}_beat", flag, "1",
                     f"1 if the last pump beat reached the {what} stop")
            c.output(f"{timed}_time_beat", timing, "s",
                     f"time into the last beat's {timed} phase when the {what} stop was met")
        c.on(systole, at_onset, ejected)
        c.on(systole, count, count + 1.0)
        c.on(systole, stroke, ejected - at_onset)
        c.on(systole, t_sys, c.time)
        c.output("stroke_volume_beat", stroke, "ml", "volume ejected in the last pump beat")
        c.output("onsets", count, "1", "pump systole onsets counted")
