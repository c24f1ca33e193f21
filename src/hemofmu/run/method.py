"""How a scenario is run, as a value: which solver and which way to periodic steady state.

The command line's `--solver` and `--steady` flags become one `RunMethod`, checked once.
"""

from __future__ import annotations

from dataclasses import dataclass

from hemofmu.errors import InputError

SOLVERS = ("kernel", "reference")
STEADY = ("beats", "shooting")


@dataclass(frozen=True)
class RunMethod:
    """`solver`: "kernel" (the compiled FMU of the scenario's netlist, from the kernel cache,
    in co-simulation through fmpy) or "reference" (CasADi IDAS, every event located).
    `steady`: "beats" (beat after beat) or "shooting" (Newton shooting on the reference
    solver, hemofmu.solve.shooting, then a few beats from the periodic state)."""

    solver: str = "kernel"
    steady: str = "beats"

    @classmethod
    def from_flags(cls, solver: str | None, steady: str, duration: float | None) -> RunMethod:
        """The method of `--solver`, `--steady` and `--duration` (s): solver defaults to
        "kernel" for beats and must be "reference" for shooting, which runs to periodic
        steady state (no duration); a bad combination is an InputError naming the flag."""
        if steady not in STEADY:
            raise InputError("--steady", steady, f"unknown method; choose {', '.join(STEADY)}")
        solver = solver or ("reference" if steady == "shooting" else "kernel")
        if steady == "shooting" and (solver != "reference" or duration is not None):
            raise InputError("--steady", steady, "shooting runs use the reference solver "
                             "to periodic steady state (no --solver kernel, no --duration)")
        if solver not in SOLVERS:
            raise InputError("--solver", solver, f"unknown solver; choose {', '.join(SOLVERS)}")
        return cls(solver, steady)

    def check_solver_settings(self, solver_settings: dict[str, float]) -> None:
        """Kernel solver settings (`--set solver.*`) are an InputError for the reference solver."""
        if solver_settings and self.solver != "kernel":
            raise InputError("--set", next(iter(solver_settings)), "solver settings are the "
                             "kernel's; the reference solver has none")
