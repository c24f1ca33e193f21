"""The estimate-fed beat source with a sensor-fault detector on its sample stream, and the
pump plan that falls back to the safe setting on the detector's alarm.

    FMU ─▶ EstimatedBeats: SensorStream ─▶ BeatEstimator ─▶ BeatReading (fault = "" or alarm)
                               └─ every sample ─▶ FaultDetector ─▶ on_alarm (a master's callback)
    FallbackController: the law while fault == "", the safe setting from the first fault on

`GuardedBeats` declares the estimator's inputs plus the driver's own set pressures (P_min,
which the controller sets, and P_max: the firmware knows both; no blood-side variable), so
the control path still sees nothing of the monitor. The detector hears each sensed sample
through the estimator source's `listeners` with the set pressure of that sample's phase.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hemofmu.fmu.beat_source import PumpPort, SourceFactory
from hemofmu.fmu.pump_control_loop import PumpPlan
from hemofmu.fmu.pump_controller import BeatReading, ControllerSettings, DriverSetting
from hemofmu.fmu.safe_fallback import FallbackController
from hemofmu.vad.beat_estimator import DeviceConstants
from hemofmu.vad.estimated_beats import EstimatedBeats
from hemofmu.vad.fault_detector import FaultAlarm, FaultDetector
from hemofmu.vad.fault_limits import FaultLimits
from hemofmu.vad.sensor_faults import SensorFault
from hemofmu.vad.sensor_set import SensorSet


class GuardedBeats:
    """A BeatSource: EstimatedBeats with a FaultDetector on its stream (module docstring)."""

    def __init__(self, port: PumpPort, p_max: str, sensors: SensorSet,
                 constants: DeviceConstants, limits: FaultLimits, seed: int = 1,
                 noise_scale: float = 1.0, faults: tuple[SensorFault, ...] = (),
                 on_alarm: Callable[[FaultAlarm], None] | None = None) -> None:
        self.estimated = EstimatedBeats(port, sensors, constants, seed, noise_scale, faults)
        self.detector = FaultDetector(sensors, limits, on_alarm)
        self.inputs = (*self.estimated.inputs, port.p_min, p_max)
        self.drive = (np.nan, np.nan)  # mmHg: P_max, P_min now
        self.estimated.listeners.append(self._hear)

    def _hear(self, time: float, systole: bool, sensed: dict[str, float]) -> None:
        p_max, p_min = self.drive
        self.detector.update(time, systole, sensed, p_max if systole else p_min)

    def observe(self, time: float, values: np.ndarray) -> None:
        """The estimator's inputs and the set pressures at `time` (s)."""
        p_min, p_max = values[-2:]
        self.drive = (float(p_max), float(p_min))
        self.estimated.observe(time, values[:-2])

    def reading(self, time: float, values: np.ndarray) -> BeatReading:
        """The estimator's reading, carrying the first alarm raised so far (if any)."""
        reading = self.estimated.reading(time, values[:-2])
        alarms = self.detector.alarms
        return replace(reading, fault=str(alarms[0])) if alarms else reading


@dataclass(frozen=True)
class GuardedPump:
    """What a guarded pump plan needs beside its port: the driver's P_max name, its sensors,
    detector limits (with the safe setting), device constants, the stream's seed, noise
    scale and injected faults, and a master's alarm callback."""

    p_max: str
    sensors: SensorSet
    limits: FaultLimits
    constants: DeviceConstants
    seed: int = 1
    noise_scale: float = 1.0
    faults: tuple[SensorFault, ...] = ()
    on_alarm: Callable[[FaultAlarm], None] | None = None

    def source(self) -> SourceFactory:
        """The source factory (one GuardedBeats per run)."""
        return lambda port: GuardedBeats(port, self.p_max, self.sensors, self.constants,
                                         self.limits, self.seed, self.noise_scale,
                                         self.faults, self.on_alarm)

    def plan(self, port: PumpPort, start: DriverSetting,
             controller: ControllerSettings) -> PumpPlan:
        """A pump plan: this source, the law with its fallback to the limits' safe setting."""
        return PumpPlan(port, start,
                        lambda: FallbackController(controller, safe=self.limits.safe),
                        self.source())
