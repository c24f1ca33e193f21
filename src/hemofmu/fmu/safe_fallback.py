"""The pump controller with a safe fallback: once a beat reading carries a sensor fault
(`BeatReading.fault`, raised by the source's fault detector), the control law is set aside
and every later beat gets the declared safe setting, latched until `acknowledge()` (a
clinician's or master's reset after the sensor is mended).

A pneumatic driver without trustworthy sensors can still drive the pump open loop: a slow
rate with long phases fills and empties fully in most patients without feedback (the safe
setting is data, models/sensors/detectors/*.toml). Like every command of the law, the safe
setting is clamped to the driver's declared ranges and the controller's own, so no command
ever leaves them; a safe setting outside them is clamped and the clamp logged. The fallback
is logged with the alarm that caused it; the alarm itself reaches a master through the
detector's callback at the sample it is raised (hemofmu.vad.fault_detector).
"""

from __future__ import annotations

from dataclasses import dataclass

from hemofmu.fmu.pump_controller import BeatReading, DriverSetting, PumpController

SAFE = DriverSetting(60.0, 0.45, -40.0)  # the default safe setting (1/min, 1, mmHg): the
# detector file's (models/sensors/detectors/polpdu_driver.toml) unless given


@dataclass
class FallbackController(PumpController):
    """The per-beat law (hemofmu.fmu.pump_controller) with the fallback (module docstring)."""

    safe: DriverSetting = SAFE
    engaged: str = ""  # the fault that engaged the fallback ("" while the law runs)
    engaged_at: float = float("nan")  # s

    def acknowledge(self, time: float) -> None:
        """Hand control back to the law (the sensor mended), at `time` (s)."""
        if self.engaged:
            self.log.append(f"t = {time:.3f} s: fallback acknowledged ({self.engaged})")
        self.engaged, self.engaged_at = "", float("nan")

    def update(self, time: float, current: DriverSetting, beat: BeatReading) -> DriverSetting:
        """The next beat's setting: the law's, or the safe setting once a fault was read."""
        if beat.fault and not self.engaged:
            self.engaged, self.engaged_at = beat.fault, time
            self.log.append(f"t = {time:.3f} s: {beat.fault}; safe setting {self.safe.bpm:g} "
                            f"/min, SYS {self.safe.sys:g}, P_min {self.safe.p_min:g} mmHg")
        if not self.engaged:
            return super().update(time, current, beat)
        bpm = self._clamped("BPM", self.safe.bpm, time)
        return DriverSetting(bpm, self._clamped("SYS", self.safe.sys, time),
                             self._clamped("P_min", self.safe.p_min, time))
