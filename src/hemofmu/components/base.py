"""The acausal component layer: ports, parameters, states, algebraics, modes, residuals.

A component is a small class whose `equations(c)` method declares everything through a
`Scope` `c`; it does no numerics and no I/O. The flattening step (`hemofmu.model.network`)
collects the scopes of all components into one flat DAE.

Sign convention: a hydraulic port carries pressure p (mmHg) and flow q (ml/s), q positive
into the component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import casadi as ca

HEART_RHYTHM = "heart_rhythm"  # role of the heart's phase (beats): beats are counted by it
PUMP_RHYTHM = "pump_rhythm"  # role of an asynchronous pump's phase (beats)
RHYTHMS = (HEART_RHYTHM, PUMP_RHYTHM)


@dataclass(frozen=True)
class ParameterSpec:
    """A parameter a component needs: name, unit, description, whether it must be > 0, and
    its declared range [minimum, maximum] (values outside are refused)."""

    name: str
    unit: str
    description: str
    positive: bool = True
    tunable: bool = True
    maximum: float = math.inf
    minimum: float = -math.inf


@dataclass(frozen=True)
class Port:
    """A hydraulic port: pressure p (mmHg) and flow q into the component (ml/s)."""

    p: ca.SX
    q: ca.SX


@dataclass
class Variable:
    """One named scalar of the flat model (state, algebraic, mode, input or output)."""

    name: str
    symbol: ca.SX
    unit: str
    description: str = ""
    start: ca.SX | float = 0.0
    is_port: bool = False
    periodic: bool = True  # False for states that only accumulate (phases, volume counters)
    role: str = ""  # a state's job the generic code looks for: HEART_RHYTHM or PUMP_RHYTHM


@dataclass
class Latch:
    """A discrete variable held between events and set by rules when their trigger rises.

    Each rule is (trigger, value): at an event, a rule fires when its trigger (an expression
    of the modes) goes from below 0.5 before the event to above it after; the latch then
    takes `value` (of t, x, z, u, p, the new modes and the latches' values before the event).
    Of several rules firing at once the one declared last wins. Latches feed outputs only.
    """

    variable: Variable
    rules: list[tuple[ca.SX, ca.SX]] = field(default_factory=list)


@dataclass
class Scope:
    """What one component instance declares; filled by `Component.equations`."""

    path: str
    time: ca.SX
    options: dict
    parameters: dict[str, ca.SX] = field(default_factory=dict)
    parameter_specs: list[ParameterSpec] = field(default_factory=list)
    ports: dict[str, Port] = field(default_factory=dict)
    states: list[Variable] = field(default_factory=list)
    derivatives: list[ca.SX] = field(default_factory=list)
    algebraics: list[Variable] = field(default_factory=list)
    residuals: list[ca.SX] = field(default_factory=list)
    modes: list[Variable] = field(default_factory=list)
    guards: list[ca.SX] = field(default_factory=list)
    signal_inputs: dict[str, Variable] = field(default_factory=dict)
    signal_outputs: dict[str, ca.SX] = field(default_factory=dict)
    outputs: list[tuple[str, ca.SX, str]] = field(default_factory=list)
    output_descriptions: dict[str, str] = field(default_factory=dict)
    blood_volume: list[ca.SX] = field(default_factory=list)
    fill_weights: list[tuple[int, ca.SX]] = field(default_factory=list)
    constraints: list[tuple[ca.SX, str]] = field(default_factory=list)
    latches: list[Latch] = field(default_factory=list)

    def constraint(self, expr: ca.SX, message: str) -> None:
        """Require expr(parameters) > 0 (checked on load and by the FMU's fmi2SetReal)."""
        self.constraints.append((expr, f"{self.path}: {message}"))

    def _name(self, local: str) -> str:
        return f"{self.path}.{local}"

    def param(self, spec: ParameterSpec) -> ca.SX:
        """Declare a parameter; its value comes from the parameter file."""
        sym = ca.SX.sym(self._name(spec.name))
        self.parameters[spec.name] = sym
        self.parameter_specs.append(spec)
        return sym

    def port(self, name: str) -> Port:
        """Declare a hydraulic port with pressure (mmHg) and inflow (ml/s) variables."""
        p = self.algebraic(f"{name}.p", "mmHg", is_port=True)
        q = self.algebraic(f"{name}.q", "ml/s", is_port=True)
        port = Port(p, q)
        self.ports[name] = port
        return port

    def state(self, name: str, unit: str, start: ca.SX | float, description: str = "",
              periodic: bool = True, role: str = "") -> ca.SX:
        """Declare a differential state with a start value (expression of parameters).

        `periodic=False` marks a state that only accumulates (a counter such as the volume
        ejected so far): it is left out when beat-start states are compared. `role`
        HEART_RHYTHM marks the heart's beat clock (a phase in beats, one per model),
        PUMP_RHYTHM an asynchronous pump's; both are accumulating, never periodic.
        """
        if role and periodic:
            raise ValueError(f"{self._name(name)}: a rhythm ({role}) accumulates; "
                             "declare it periodic=False")
        sym = ca.SX.sym(self._name(name))
        self.states.append(Variable(self._name(name), sym, unit, description, start,
                                    periodic=periodic, role=role))
        self.derivatives.append(ca.SX(0))
        return sym

    def der(self, state: ca.SX, rhs: ca.SX) -> None:
        """Set d(state)/dt = rhs."""
        index = next(i for i, v in enumerate(self.states) if ca.is_equal(v.symbol, state))
        self.derivatives[index] = rhs

    def algebraic(self, name: str, unit: str, start: float = 0.0, is_port: bool = False,
                  description: str = "") -> ca.SX:
        """Declare an algebraic variable (initial guess `start`)."""
        sym = ca.SX.sym(self._name(name))
        self.algebraics.append(Variable(self._name(name), sym, unit, description, start, is_port))
        return sym

    def residual(self, expr: ca.SX) -> None:
        """Add an algebraic equation 0 = expr."""
        self.residuals.append(expr)

    def mode(self, name: str, description: str = "") -> ca.SX:
        """Declare a discrete mode (0 or 1), constant between events."""
        sym = ca.SX.sym(self._name(name))
        self.modes.append(Variable(self._name(name), sym, "1", description, 0.0))
        self.guards.append(ca.SX(0))
        return sym

    def guard(self, mode: ca.SX, expr: ca.SX) -> None:
        """Set the guard of a mode: the mode toggles when (2 m - 1) * expr crosses below 0.

        With expr = the pressure difference across a diode and m = open, the valve opens
        when the difference turns positive and closes when it turns negative.
        """
        index = next(i for i, v in enumerate(self.modes) if ca.is_equal(v.symbol, mode))
        self.guards[index] = expr

    def latch(self, name: str, unit: str, start: float, description: str = "") -> ca.SX:
        """Declare a latch (a discrete variable set at events by `on` rules), value `start`."""
        sym = ca.SX.sym(self._name(name))
        self.latches.append(Latch(Variable(self._name(name), sym, unit, description, start)))
        return sym

    def on(self, trigger: ca.SX, latch: ca.SX, value: ca.SX) -> None:
        """When `trigger` (of the modes) rises through 0.5 at an event, set `latch` to `value`."""
        target = next(k for k in self.latches if ca.is_equal(k.variable.symbol, latch))
        target.rules.append((trigger, value))

    def signal_in(self, name: str, unit: str) -> ca.SX:
        """Declare a signal input; connected to a signal output, or else a model input."""
        sym = ca.SX.sym(self._name(name))
        self.signal_inputs[name] = Variable(self._name(name), sym, unit)
        return sym

    def signal_out(self, name: str, expr: ca.SX) -> None:
        """Offer a signal output to other components."""
        self.signal_outputs[name] = expr

    def output(self, name: str, expr: ca.SX, unit: str, description: str) -> None:
        """Name a derived quantity so it can be recorded and plotted; the description
        reaches the FMU's modelDescription."""
        self.outputs.append((self._name(name), expr, unit))
        self.output_descriptions[self._name(name)] = description

    def holds_blood(self, volume: ca.SX, fill_weight: ca.SX | None = None) -> None:
        """Count a volume state (ml) in the total blood volume.

        `fill_weight` (ml/mmHg) is how much of the blood-volume correction at start this
        volume takes: the compliances share it in proportion to their compliance.
        """
        self.blood_volume.append(volume)
        if fill_weight is not None:
            index = next(i for i, v in enumerate(self.states) if ca.is_equal(v.symbol, volume))
            self.fill_weights.append((index, fill_weight))


REGISTRY: dict[str, type[Component]] = {}  # netlist type name -> class, filled by subclassing


class Component:
    """Base class: subclasses list their parameters and write `equations`.

    Every subclass registers itself under its class name (the netlist's `type`), unless
    declared `class Name(Component, abstract=True)` (a base for other components)."""

    parameters: ClassVar[tuple[ParameterSpec, ...]] = ()
    options: ClassVar[dict[str, float]] = {}

    def __init_subclass__(cls, abstract: bool = False, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if abstract:
            return
        if cls.__name__ in REGISTRY:
            raise TypeError(f"two components are named {cls.__name__}: "
                            f"{REGISTRY[cls.__name__].__module__} and {cls.__module__}")
        REGISTRY[cls.__name__] = cls

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        """Declare ports, states, algebraics and residuals in scope `c`."""
        raise NotImplementedError


class OnePort(Component, abstract=True):
    """A two-terminal element: inlet and outlet ports, the through-flow q = inlet.q."""

    def two_ports(self, c: Scope) -> tuple[Port, Port]:
        """Declare inlet and outlet and the flow balance inlet.q + outlet.q = 0."""
        inlet = c.port("inlet")
        outlet = c.port("outlet")
        c.residual(inlet.q + outlet.q)
        return inlet, outlet
