"""Running and controlling FMUs from Python (the fmpy side)."""
