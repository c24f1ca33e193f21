"""Code generation: flat Dae -> CasADi C kernel -> FMI 2.0 FMU (co-simulation, model exchange)."""
