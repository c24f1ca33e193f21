"""The flat, semi-explicit, index-1 hybrid DAE that everything downstream works on.

    dx/dt = ode(t, x, z, u, p, m)      differential states x
    0     = alg(t, x, z, u, p, m)      algebraic variables z
    g     = guard(t, x, z, u, p, m)    mode m_i toggles when (2 m_i - 1) g_i crosses below 0
    y     = out(t, x, z, u, p, m, d)   named outputs
    x(0)  = x0(p)                      start state
    d+    = latch(t, x, z, u, p, m, d, m-)   latches, re-evaluated after every mode change

Modes m are 0/1 values held constant between events: the switched equations of the
valves and the coronary flows are `if_else(m, ...)`, and a solver that holds m fixed over
a step and locates the zero of the guard treats every switch as an event. Latches d are
discrete values that only outputs read (per-beat flags, a stroke volume): at each event,
once the modes are consistent again, d+ is computed from the modes before (m-) and after.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from hemofmu.components.base import HEART_RHYTHM, RHYTHMS, ParameterSpec
from hemofmu.errors import InputError


@dataclass(frozen=True)
class Dae:
    """A frozen flat DAE: named symbols, expressions and metadata (units, parameter specs)."""

    t: ca.SX
    x: ca.SX
    z: ca.SX
    u: ca.SX
    p: ca.SX
    m: ca.SX
    ode: ca.SX
    alg: ca.SX
    guard: ca.SX
    y: ca.SX
    x0: ca.SX
    z0: ca.SX
    x_names: tuple[str, ...]
    z_names: tuple[str, ...]
    u_names: tuple[str, ...]
    p_names: tuple[str, ...]
    m_names: tuple[str, ...]
    y_names: tuple[str, ...]
    units: dict[str, str]
    parameter_specs: dict[str, ParameterSpec]
    aliases: dict[str, str]
    u_start: tuple[float, ...] = ()
    constraint: ca.SX = field(default_factory=lambda: ca.SX(0, 1))  # each > 0, of p only
    constraint_messages: tuple[str, ...] = ()
    d: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    m_prev: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    d_update: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    d_names: tuple[str, ...] = ()
    d_start: tuple[float, ...] = ()
    x_periodic: tuple[bool, ...] = ()
    x_roles: tuple[str, ...] = ()  # per state: "" or a role (components.base.RHYTHMS)
    index_groups: tuple[str, ...] = ()  # the netlist's summary index groups (hemofmu.solve.indices)
    descriptions: dict[str, str] = field(default_factory=dict)  # variable name -> what it is
    symbols: dict[str, str] = field(default_factory=dict)  # the netlist's symbol -> path
    study_parameters: tuple[str, ...] = ()  # a global analysis's default parameters
    plots: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=dict)  # a run's
    #   figures (the netlist's [plots]): NAME -> panel label -> symbols

    @property
    def inputs(self) -> list[ca.SX]:
        """The common argument list of every DAE function: t, x, z, u, p, m."""
        return [self.t, self.x, self.z, self.u, self.p, self.m]

    def function(self, name: str, outputs: list[ca.SX], output_names: list[str]) -> ca.Function:
        """A CasADi Function of (t, x, z, u, p, m) returning `outputs`."""
        return ca.Function(name, self.inputs, outputs, ["t", "x", "z", "u", "p", "m"], output_names)

    @cached_property
    def f_dae(self) -> ca.Function:
        """(t, x, z, u, p, m) -> (ode, alg)."""
        return self.function("dae", [self.ode, self.alg], ["ode", "alg"])

    @cached_property
    def f_guard(self) -> ca.Function:
        """(t, x, z, u, p, m) -> guard values."""
        return self.function("guard", [self.guard], ["guard"])

    def function_with_latches(self, name: str, outputs: list[ca.SX],
                              output_names: list[str]) -> ca.Function:
        """A CasADi Function of (t, x, z, u, p, m, d) returning `outputs`."""
        return ca.Function(name, [*self.inputs, self.d], outputs,
                           ["t", "x", "z", "u", "p", "m", "d"], output_names)

    @cached_property
    def f_output(self) -> ca.Function:
        """(t, x, z, u, p, m, d) -> named outputs y."""
        return self.function_with_latches("output", [self.y], ["y"])

    def latch_function(self, name: str) -> ca.Function:
        """(t, x, z, u, p, m, d, m_prev) -> latches after an event from modes m_prev to m."""
        return ca.Function(name, [*self.inputs, self.d, self.m_prev], [self.d_update],
                           ["t", "x", "z", "u", "p", "m", "d", "m_prev"], ["d_next"])

    @cached_property
    def f_latch(self) -> ca.Function:
        """The latch update as `latch_function("latch")`."""
        return self.latch_function("latch")

    @cached_property
    def phase_names(self) -> tuple[str, ...]:
        """The rhythm states (beats): the heart's phase and asynchronous pumps' phases."""
        return tuple(name for name, role in zip(self.x_names, self.x_roles, strict=True)
                     if role in RHYTHMS)

    @cached_property
    def heart_phase(self) -> str | None:
        """The state that counts heart beats (role HEART_RHYTHM), None without a heart."""
        hearts = [name for name, role in zip(self.x_names, self.x_roles, strict=True)
                  if role == HEART_RHYTHM]
        if len(hearts) > 1:
            raise ValueError(f"more than one heart rhythm: {', '.join(hearts)}")
        return hearts[0] if hearts else None

    @cached_property
    def f_phase_rates(self) -> ca.Function:
        """p -> d(phase)/dt (beats/s) of each phase state, taken from the model's ode."""
        rows = ca.vertcat(*[self.ode[self.x_names.index(n)] for n in self.phase_names])
        if ca.depends_on(rows, ca.vertcat(self.x, self.z, self.u, self.m, self.t)):
            raise ValueError("a phase rate depends on more than the parameters")
        return ca.Function("phase_rates", [self.p], [rows], ["p"], ["rates"])

    @cached_property
    def f_constraint(self) -> ca.Function:
        """p -> parameter constraints, each required > 0."""
        return ca.Function("constraint", [self.p], [self.constraint], ["p"], ["g"])

    def violated(self, values: np.ndarray) -> str | None:
        """The message of the first parameter constraint `values` break, else None."""
        if not self.constraint_messages:
            return None
        g = np.asarray(self.f_constraint(values)).ravel()
        bad = np.flatnonzero(~(g > 0.0))
        return self.constraint_messages[bad[0]] if bad.size else None

    @cached_property
    def f_start(self) -> ca.Function:
        """p -> (x0, z0): start state and algebraic guess."""
        return ca.Function("start", [self.p], [self.x0, self.z0], ["p"], ["x0", "z0"])

    def parameter_name(self, name: str, origin: str,
                       unknown: str = "unknown parameter (not in the model)") -> str:
        """The full name of a user's parameter name: a full path, a short alias (HR, Emax_lv)
        or a unique dotted suffix of a path (`mitral_valve.R`); else an InputError naming
        `origin` and `name` (with the message `unknown`, or the candidates if ambiguous)."""
        if name in self.parameter_specs:
            return name
        if name in self.aliases and self.aliases[name] in self.parameter_specs:
            return self.aliases[name]
        matches = [p for p in self.p_names if p.endswith("." + name)]
        if len(matches) == 1:
            return matches[0]
        if matches:
            raise InputError(origin, name, f"ambiguous: {', '.join(matches)}")
        raise InputError(origin, name, unknown)

    def parameter_index(self, name: str, origin: str) -> int:
        """Position in `p_names` of a user's parameter name (as `parameter_name`)."""
        return self.p_names.index(self.parameter_name(name, origin))

    def index(self, kind: str, name: str) -> int:
        """Position of variable `name` among x, z, u, p, m or y (`kind` is that letter)."""
        names = getattr(self, f"{kind}_names")
        resolved = self.aliases.get(name, name)
        try:
            return names.index(resolved)
        except ValueError:
            raise KeyError(f"no {kind} variable named {name!r}") from None
