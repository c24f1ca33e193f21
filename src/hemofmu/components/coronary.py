"""The coronary circulation (CC) block of the paper, Eqs. 2-19.

        inlet (aortic root, P_il)
          │ Q_art
        [R_lca]                             Eq. 2
          │ P_lca (bifurcation)
     ┌────┴─────┐
  Q_lcx1      Q_lad1       forward R_x1 / backward R_x1 + beta V_x^-2   Eqs. 6, 7, 11, 12
  [lcx bed]   [lad bed]    P_x = V_x / C_x + P_sqz, P_sqz = k_sqz P_lv   Eqs. 3, 4
  Q_lcx2      Q_lad2       forward R_x2 + beta V_x^-2 / backward R_x2   Eqs. 8, 9, 13, 14
     └────┬─────┘
          │ P_ven = V_ven / chi_ven exp(sigma (V_ven - V_ven0))          Eq. 5
     ┌────┴─────┐
   Q_ven      Q_ex         sinus and extraordinary (Thebesian) drainage  Eqs. 10, 15, 16
   sinus      thebesian    ports, both to the right atrium (P_ra)
    dV_lcx/dt = Q_lcx1 - Q_lcx2, dV_lad/dt = Q_lad1 - Q_lad2,
    dV_ven/dt = Q_lcx2 + Q_lad2 - Q_ven - Q_ex                            Eqs. 17-19

Readings of the typeset equations (subscripts are garbled in the source):
- Eq. 3 is the lcx bed: P_lcx = V_lcx / C_lcx + P_sqz (printed as P_lca, C_lca).
- Eqs. 6-16 as printed: the plain R holds for flows "to the coronary capillaries"
  (P_lca >= P_lcx, P_lca >= P_lad, P_ven >= P_lcx, P_ven >= P_lad, P_ra >= P_ven), and
  R + beta V^-2 for flows "from the coronary capillaries" (the opposite conditions, with
  Eqs. 15-16 in that group): the volume-dependent resistance acts when blood leaves a
  compartment, V the volume of the compartment it leaves. So Q_x1 is plain forward and
  R_x1 + beta V_x^-2 backward; Q_x2 is R_x2 + beta V_x^-2 forward (to the veins) and plain
  backward; Q_ven is R_ven + beta V_ven^-2 forward (to the right atrium) and plain backward.
  Each of these five is a mode with an event. Eq. 16 is printed only with beta, so Q_ex
  (offset P_venoff) is not switched: R_ex + beta V_ven^-2 in both directions.
- Eqs. 3-4 have no unstressed volume; V in beta V^-2 is floored at V_FLOOR so the
  collapsed-vessel resistance stays finite.

| parameter | unit | meaning |
|---|---|---|
| R_lca | mmHg*s/ml | coronary arterial resistance |
| R_lcx1, R_lad1 | mmHg*s/ml | capillary inflow resistances |
| R_lcx2, R_lad2 | mmHg*s/ml | capillary outflow resistances |
| C_lcx, C_lad | ml/mmHg | capillary compliances |
| k_sqz | 1 | squeeze: P_sqz = k_sqz P_lv |
| beta | mmHg*s*ml | volume-dependent resistance of outflow from a compartment |
| chi_ven | ml/mmHg | venous compliance scale |
| sigma | 1/ml | venous exponent |
| V_ven0 | ml | venous reference volume |
| R_ven | mmHg*s/ml | coronary sinus resistance (occlusion: very large) |
| R_ex | mmHg*s/ml | extraordinary venous resistance |
| P_venoff | mmHg | extraordinary path pressure offset |

Signal input `P_lv` (mmHg). References: Schreiner, Neumann & Mohl 1990 (IEEE TBME 37:956);
Lim et al. 2009 (J Physiol Sci 59:307), combined as in the paper.
"""

from __future__ import annotations

import casadi as ca

from hemofmu.components.base import Component, ParameterSpec, Scope

V_FLOOR = 1e-3  # ml: floor of V in beta V^-2
RESISTANCE = {"minimum": 1e-3, "maximum": 1e4}  # mmHg*s/ml: declared range of the resistances
COMPLIANCE = {"minimum": 1e-4, "maximum": 10.0}  # ml/mmHg: of the capillary compliances


def switched_flow(c: Scope, name: str, upstream: ca.SX, downstream: ca.SX,
                  forward_resistance: ca.SX, backward_resistance: ca.SX) -> ca.SX:
    """Flow (ml/s) upstream -> downstream through a resistance (mmHg*s/ml) per direction.

    Forward (upstream >= downstream) and backward are the two values of a mode with an event.
    """
    forward = c.mode(f"{name}.forward", f"1 when {name} flows downstream")
    drop = upstream - downstream
    c.guard(forward, drop)
    flow = drop / ca.if_else(forward > 0.5, forward_resistance, backward_resistance)
    c.output(name, flow, "ml/s", f"coronary flow {name} (positive downstream)")
    return flow


class CoronaryCirculation(Component):
    """The CC block, paper Eqs. 2-19 (sketch, readings and parameters: module docstring)."""

    parameters = (
        ParameterSpec("R_lca", "mmHg*s/ml", "coronary arterial resistance", **RESISTANCE),
        ParameterSpec("R_lcx1", "mmHg*s/ml", "lcx inflow resistance", **RESISTANCE),
        ParameterSpec("R_lad1", "mmHg*s/ml", "lad inflow resistance", **RESISTANCE),
        ParameterSpec("R_lcx2", "mmHg*s/ml", "lcx outflow resistance", **RESISTANCE),
        ParameterSpec("R_lad2", "mmHg*s/ml", "lad outflow resistance", **RESISTANCE),
        ParameterSpec("C_lcx", "ml/mmHg", "lcx capillary compliance", **COMPLIANCE),
        ParameterSpec("C_lad", "ml/mmHg", "lad capillary compliance", **COMPLIANCE),
        ParameterSpec("k_sqz", "1", "squeeze fraction of LV pressure", positive=False,
                      minimum=0.0, maximum=1.0),
        ParameterSpec("beta", "mmHg*s*ml", "volume-dependent outflow resistance",
                      positive=False, minimum=0.0, maximum=1e3),
        ParameterSpec("chi_ven", "ml/mmHg", "venous compliance scale", minimum=1e-3,
                      maximum=100.0),
        ParameterSpec("sigma", "1/ml", "venous exponent", positive=False, minimum=0.0,
                      maximum=10.0),
        ParameterSpec("V_ven0", "ml", "venous reference volume", positive=False,
                      minimum=0.0, maximum=200.0),
        ParameterSpec("R_ven", "mmHg*s/ml", "coronary sinus resistance (1e9: occluded)",
                      minimum=1e-3, maximum=1e10),
        ParameterSpec("R_ex", "mmHg*s/ml", "extraordinary venous resistance", **RESISTANCE),
        ParameterSpec("P_venoff", "mmHg", "extraordinary path offset", positive=False,
                      minimum=-50.0, maximum=50.0),
    )

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        inlet, sinus, thebesian = c.port("inlet"), c.port("sinus"), c.port("thebesian")
        squeeze = p["k_sqz"] * c.signal_in("P_lv", "mmHg")
        v_lcx = c.state("V_lcx", "ml", p["C_lcx"] * 60.0, "lcx bed volume")
        v_lad = c.state("V_lad", "ml", p["C_lad"] * 60.0, "lad bed volume")
        v_ven = c.state("V_ven", "ml", p["V_ven0"], "coronary venous volume")
        p_lca = c.algebraic("P_lca", "mmHg", start=90.0, description="bifurcation pressure")
        p_lcx = v_lcx / p["C_lcx"] + squeeze
        p_lad = v_lad / p["C_lad"] + squeeze
        p_ven = v_ven / p["chi_ven"] * ca.exp(p["sigma"] * (v_ven - p["V_ven0"]))
        p_ra = sinus.p

        def leaving(resistance: ca.SX, volume: ca.SX) -> ca.SX:
            """R + beta V^-2 (mmHg*s/ml) for blood leaving the compartment of volume V."""
            return resistance + p["beta"] / ca.fmax(volume, V_FLOOR) ** 2

        q_lcx1 = switched_flow(c, "Q_lcx1", p_lca, p_lcx, p["R_lcx1"],
                               leaving(p["R_lcx1"], v_lcx))
        q_lad1 = switched_flow(c, "Q_lad1", p_lca, p_lad, p["R_lad1"],
                               leaving(p["R_lad1"], v_lad))
        q_lcx2 = switched_flow(c, "Q_lcx2", p_lcx, p_ven, leaving(p["R_lcx2"], v_lcx),
                               p["R_lcx2"])
        q_lad2 = switched_flow(c, "Q_lad2", p_lad, p_ven, leaving(p["R_lad2"], v_lad),
                               p["R_lad2"])
        q_ven = switched_flow(c, "Q_ven", p_ven, p_ra, leaving(p["R_ven"], v_ven), p["R_ven"])
        q_ex = (p_ven - thebesian.p + p["P_venoff"]) / leaving(p["R_ex"], v_ven)
        c.output("Q_ex", q_ex, "ml/s", "extraordinary (thebesian) venous flow to the right "
                 "atrium")
        q_art = q_lcx1 + q_lad1
        c.residual(p_lca - (inlet.p - p["R_lca"] * q_art))
        c.residual(inlet.q - q_art)
        c.residual(sinus.q + q_ven)
        c.residual(thebesian.q + q_ex)
        c.der(v_lcx, q_lcx1 - q_lcx2)
        c.der(v_lad, q_lad1 - q_lad2)
        c.der(v_ven, q_lcx2 + q_lad2 - q_ven - q_ex)
        for name, expr, what in (("P_lcx", p_lcx, "lcx bed pressure"),
                                 ("P_lad", p_lad, "lad bed pressure"),
                                 ("P_ven", p_ven, "coronary venous pressure"),
                                 ("P_sqz", squeeze, "myocardial squeeze pressure")):
            c.output(name, expr, "mmHg", what)
        c.output("Q_art", q_art, "ml/s", "coronary arterial inflow")
        c.output("Q_capillary_to_vein", q_lcx2 + q_lad2, "ml/s",
                 "flow from the capillary beds to the coronary veins")
        for volume in (v_lcx, v_lad, v_ven):
            c.holds_blood(volume)
