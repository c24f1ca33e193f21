"""Code generation: the flat Dae -> CasADi C kernel -> FMI 2.0 FMU (co-simulation and model exchange)."""
