"""Passive vessel elements: compliance, resistor, resistor with inertance."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca

from hemofmu.components.base import Component, OnePort, ParameterSpec, Scope


class Compliance(Component):
    """A compliant chamber with an unstressed volume (one port to its node).

        port ──┬──
              === C, V0
               ┴ (0 mmHg)

    Equations: dV/dt = q;  p = (V - V0) / C.

    | parameter | unit    | meaning                 |
    |-----------|---------|-------------------------|
    | C         | ml/mmHg | compliance              |
    | V0        | ml      | unstressed volume       |

    Option `start_pressure` (mmHg): the initial pressure before the blood volume is
    distributed. Reference: Ursino 1998, Am J Physiol 275:H1733.
    """

    parameters = (
        ParameterSpec("C", "ml/mmHg", "compliance", minimum=1e-4, maximum=1e3),
        ParameterSpec("V0", "ml", "unstressed volume", positive=False, minimum=-1000.0,
                      maximum=5000.0),
    )
    options: ClassVar[dict[str, float]] = {"start_pressure": 10.0}

    def elastance(self, c: Scope, p: dict[str, ca.SX]) -> ca.SX:
        """The chamber's elastance p / (V - V0) (mmHg/ml): 1 / C."""
        return 1.0 / p["C"]

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        port = c.port("port")
        start = p["V0"] + p["C"] * c.options["start_pressure"]
        volume = c.state("V", "ml", start, "blood volume")
        c.der(volume, port.q)
        c.residual(port.p - (volume - p["V0"]) * self.elastance(c, p))
        c.output("p", port.p, "mmHg", "chamber pressure")
        c.holds_blood(volume, fill_weight=p["C"])


class Atrium(Compliance):
    """An atrium: the compliance of `Compliance`, stiffened while the atrium contracts.

        p = (V - V0) (1 / C + E_act e_a(t)),   dV/dt = q

    e_a is the atrial activation (signal input `activation`, from the pacemaker). With
    E_act = 0 the atrium is passive, as in Ursino 1998 (C_la = 19.23, C_ra = 31.25 ml/mmHg);
    E_act > 0 adds the atrial kick to late ventricular filling.

    | parameter | unit    | meaning                              |
    |-----------|---------|--------------------------------------|
    | C         | ml/mmHg | compliance of the relaxed atrium     |
    | V0        | ml      | unstressed volume                    |
    | E_act     | mmHg/ml | elastance added at full contraction  |

    Reference: Ursino 1998 (passive); the active term is this project's addition, in the
    time-varying-elastance form the ventricles use.
    """

    parameters = (
        *Compliance.parameters,
        ParameterSpec("E_act", "mmHg/ml", "elastance added at full atrial contraction",
                      positive=False, minimum=0.0, maximum=2.0),
    )

    def elastance(self, c: Scope, p: dict[str, ca.SX]) -> ca.SX:
        """1 / C + E_act e_a(t) (mmHg/ml), e_a the signal input `activation`."""
        return 1.0 / p["C"] + p["E_act"] * c.signal_in("activation", "1")


class PressureSource(Component):
    """A node held at a prescribed pressure: the boundary of an open-loop unit.

        port ──( P )
               ┴

    Equation: port.p = pressure, with `pressure` a signal input (a model input when left
    unconnected); the flow through the port is whatever the network draws.
    """

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        port = c.port("port")
        c.residual(port.p - c.signal_in("pressure", "mmHg"))
        c.output("q", -port.q, "ml/s", "flow the source delivers into its node")


class FlowSource(Component):
    """A prescribed flow into a node: the port of an open-loop unit to a coupled device.

        port ◀──( Q )

    Equation: port.q = -flow, with `flow` (ml/s, delivered into the network; negative
    draws from it) a signal input (a model input when left unconnected).
    """

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        port = c.port("port")
        c.residual(port.q + c.signal_in("flow", "ml/s"))
        c.output("p", port.p, "mmHg", "pressure at the source's node")


class Resistor(OnePort):
    """A linear (Poiseuille) resistance.

        inlet ──[ R ]── outlet

    Equation: q = (p_in - p_out) / R.

    | parameter | unit      | meaning    |
    |-----------|-----------|------------|
    | R         | mmHg*s/ml | resistance |
    """

    parameters = (ParameterSpec("R", "mmHg*s/ml", "resistance", minimum=1e-5, maximum=1e4),)

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        inlet, outlet = self.two_ports(c)
        c.residual(inlet.q - (inlet.p - outlet.p) / p["R"])
        c.output("q", inlet.q, "ml/s", "flow from inlet to outlet")


class Inertance(OnePort):
    """A resistance in series with a blood inertance; the flow is a state.

        inlet ──[ R ]──[ L ]── outlet

    Equation: L dq/dt = p_in - p_out - R q.

    | parameter | unit        | meaning    |
    |-----------|-------------|------------|
    | R         | mmHg*s/ml   | resistance |
    | L         | mmHg*s^2/ml | inertance  |

    Option `start_flow` (ml/s).
    """

    parameters = (
        ParameterSpec("R", "mmHg*s/ml", "resistance", minimum=1e-5, maximum=1e4),
        ParameterSpec("L", "mmHg*s^2/ml", "inertance", minimum=1e-6, maximum=1.0),
    )
    options: ClassVar[dict[str, float]] = {"start_flow": 80.0}

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        inlet, outlet = self.two_ports(c)
        flow = c.state("q", "ml/s", c.options["start_flow"], "flow")
        c.der(flow, (inlet.p - outlet.p - p["R"] * flow) / p["L"])
        c.residual(inlet.q - flow)
