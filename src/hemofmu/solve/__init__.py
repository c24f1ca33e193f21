"""Dae -> Result: the reference solver (CasADi IDAS, events located), the run loop both
solvers share, periodic steady state and Newton shooting with exact sensitivities, and the
catalogue of beat indices computed from a Result."""
