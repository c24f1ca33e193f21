"""Heart valves: switched (diode-like) elements whose switching is an event."""

from __future__ import annotations

import casadi as ca

from hemofmu.components.base import OnePort, ParameterSpec, Scope


class Valve(OnePort):
    """A valve switched on the pressure difference across it.

        inlet ──▶|── outlet

    Equations, with the discrete mode `open` (1 open, 0 closed):
        q = (p_in - p_out) / R_open     if open
        q = (p_in - p_out) / R_closed   if closed (leak; very large R_closed = tight valve)
    Guard: p_in - p_out. The valve opens when it turns positive and closes when it turns
    negative; q is continuous at the switch (q = 0 at dp = 0), so no re-initialisation.

    | parameter | unit      | meaning               |
    |-----------|-----------|-----------------------|
    | R_open    | mmHg*s/ml | forward resistance    |
    | R_closed  | mmHg*s/ml | closed (leak) resistance |
    """

    parameters = (
        ParameterSpec("R_open", "mmHg*s/ml", "forward resistance", minimum=1e-5, maximum=1.0),
        ParameterSpec("R_closed", "mmHg*s/ml", "closed (leak) resistance",
                      minimum=1.0, maximum=1e9),
    )

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        inlet, outlet = self.two_ports(c)
        is_open = c.mode("open", "1 when the valve is open")
        pressure_drop = inlet.p - outlet.p
        resistance = ca.if_else(is_open > 0.5, p["R_open"], p["R_closed"])
        c.residual(inlet.q - pressure_drop / resistance)
        c.guard(is_open, pressure_drop)
        c.output("q", inlet.q, "ml/s", "flow through the valve")
