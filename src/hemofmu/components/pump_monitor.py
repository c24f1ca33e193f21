"""Per-pump-beat indices of a pneumatic pump, latched at each pump-beat boundary.

    driver.systole ──┐  inflow.open ──┐  outflow.open ──┐   chamber rooms, outflow.q
                     ▼                ▼                 ▼
                   [ PumpBeatMonitor ] ──▶ full_fill_beat, full_empty_beat, stroke_volume_beat

A pump beat runs from one onset of the driver's systole to the next (ejection, then
filling). During the beat the monitor notes whether the inflow valve closed at the
full-fill stop and whether the outflow valve closed at the full-empty stop (room to the
stop within FULL_MARGIN); at the next systole onset it latches both flags and the volume
ejected through the outflow cannula during the beat. These are the quantities a pump
controller samples once per beat (the clinical rule: fill fully and empty fully every beat).

    d(ejected)/dt = Q_out                                (volume counter, ml)
    at inflow closing:  filled  := filled  or fill_room  <= FULL_MARGIN
    at outflow closing: emptied := emptied or empty_room <= FULL_MARGIN
    at systole onset:   full_fill_beat := filled, full_empty_beat := emptied,
                        stroke_volume_beat := ejected - ejected at the last onset,
                        onsets += 1, filled := emptied := 0

Signal inputs: `systole`, `inflow_open`, `outflow_open` (modes, 0/1), `fill_room`,
`empty_room` (ml), `outflow` (ml/s). No parameters.
"""

from __future__ import annotations

import casadi as ca

from hemofmu.components.base import Component, Scope

FULL_MARGIN = 0.5  # ml, how close to an end stop counts as full fill / full empty


class PumpBeatMonitor(Component):
    """Full fill, full empty and stroke volume of the last completed pump beat (module doc)."""

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        systole = c.signal_in("systole", "1")
        ejected = c.state("ejected", "ml", 0.0, "volume ejected through the outflow so far",
                          periodic=False)
        c.der(ejected, c.signal_in("outflow", "ml/s"))
        beat_start = c.latch("ejected_at_onset", "ml", 0.0, "`ejected` at the last onset")
        count = c.latch("onsets", "1", 0.0, "pump systole onsets since the start (a run that "
                        "starts at an onset counts that one)")
        stroke = c.latch("stroke_volume_beat", "ml", 0.0,
                         "volume ejected in the last completed pump beat")
        c.on(systole, beat_start, ejected)
        c.on(systole, count, count + 1.0)
        c.on(systole, stroke, ejected - beat_start)
        for valve, room, seen_name, flag_name, what in (
                ("inflow_open", "fill_room", "filled", "full_fill_beat", "full fill"),
                ("outflow_open", "empty_room", "emptied", "full_empty_beat", "full empty")):
            seen = c.latch(seen_name, "1", 0.0, f"{what} reached in the current pump beat")
            flag = c.latch(flag_name, "1", 0.0, f"{what} reached in the last completed pump beat")
            at_stop = ca.if_else(c.signal_in(room, "ml") <= FULL_MARGIN, 1.0, 0.0)
            c.on(1.0 - c.signal_in(valve, "1"), seen, ca.fmax(seen, at_stop))
            c.on(systole, flag, seen)
            c.on(systole, seen, 0.0)
            c.output(flag_name, flag, "1")
        c.output("stroke_volume_beat", stroke, "ml")
        c.output("onsets", count, "1")
