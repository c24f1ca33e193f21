"""The scenario file a calibration writes: the start scenario with the estimates as
overrides, usable as a scenario in models/scenarios/."""

from __future__ import annotations

from pathlib import Path

from hemofmu.studies.calibrate import Calibration


def scenario_text(calibration: Calibration, targets_path: Path) -> str:
    """A scenario file: the start scenario's parameter files, its overrides (events folded
    in) and the estimates as overrides - usable as a scenario base in models/scenarios/."""
    model = calibration.model
    scenario = model.scenario
    dae, origin = model.dae, str(scenario.path)
    names = dict.fromkeys([dae.parameter_name(k, origin) for k in scenario.overrides]
                          + [dae.parameter_name(e.name, origin) for e in scenario.events]
                          + calibration.parameters)
    base = ", ".join(f'"{f.stem}"' for f in scenario.parameter_files)
    lines = [f'description = "{scenario.name} calibrated to {targets_path.name} '
             f'(hemofmu calibrate)"', f"parameters = [{base}]",
             f'netlist = "{scenario.netlist.stem}"', f"duration = {scenario.duration}", "",
             "[overrides]"]
    for name in names:
        source = (f"calibrated to {targets_path.name}" if name in calibration.parameters
                  else f"scenario {scenario.name}")
        lines.append(f'"{name}" = {{ value = {model.value(name)!r}, unit = '
                     f'"{dae.parameter_specs[name].unit}", source = "{source}" }}')
    return "\n".join(lines) + "\n"
