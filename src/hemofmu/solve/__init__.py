"""Solvers on top of the reference simulator: periodic steady state by Newton shooting."""
