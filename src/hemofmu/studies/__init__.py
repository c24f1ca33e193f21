"""Studies over many runs or many linearisations: Jacobians, sensitivities, calibration."""
