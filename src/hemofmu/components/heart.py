"""The heart: the pacemaker (activation e(t)) and the ventricle of the paper's Eq. 1."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca

from hemofmu.components.base import HEART_RHYTHM, Component, ParameterSpec, Scope


class Pacemaker(Component):
    """Cardiac phase and the normalised elastance (activation) e(t).

    The phase phi (beats) is a state, dphi/dt = HR / 60, so the heart rate can change
    mid-run without a jump. Within a beat of period T = 60 / HR, at t_c = (phi - floor(phi)) T:
        e = sin^2(pi t_c / T_sys) for t_c < T_sys, else 0;  T_sys = T_sys0 - k_sys / T.
    e and its slope are continuous at the beat boundary and at T_sys.

    The atria contract AV_delay before the ventricles (the PR interval): at the atrial beat
    time t_a = (phi_a - floor(phi_a)) T with phi_a = phi + AV_delay / T,
        e_a = sin^2(pi t_a / T_as) for t_a < T_as, else 0.

    | parameter | unit  | meaning                               |
    |-----------|-------|---------------------------------------|
    | HR        | 1/min | heart rate                            |
    | Tsys0     | s     | systole duration at HR -> 0           |
    | ksys      | s^2   | shortening of systole with rate       |
    | AV_delay  | s     | atrial onset before ventricular onset |
    | Tas       | s     | atrial systole duration T_as          |

    Signal outputs: `activation` (1), `atrial_activation` (1), `phase` (beats),
    `beat_time` (s). Reference: Ursino 1998, Am J Physiol 275:H1733 (the atrial timing is
    this project's addition: AV_delay is the PR interval).
    """

    parameters = (
        ParameterSpec("HR", "1/min", "heart rate", minimum=20.0, maximum=300.0),
        ParameterSpec("Tsys0", "s", "systole duration at zero rate", minimum=0.05,
                      maximum=2.0),
        ParameterSpec("ksys", "s^2", "systole shortening with rate", positive=False,
                      minimum=0.0, maximum=1.0),
        ParameterSpec("AV_delay", "s", "atrial onset before ventricular onset", minimum=0.02,
                      maximum=0.4),
        ParameterSpec("Tas", "s", "atrial systole duration", minimum=0.02, maximum=0.4),
    )

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        phase = c.state("phase", "1", 0.0, "cardiac phase in beats", periodic=False,
                        role=HEART_RHYTHM)
        c.der(phase, p["HR"] / 60.0)
        period = 60.0 / p["HR"]
        beat_time = (phase - ca.floor(phase)) * period
        t_sys = p["Tsys0"] - p["ksys"] / period
        c.constraint(t_sys, "systole T_sys = Tsys0 - ksys/T must be > 0")
        c.constraint(period - t_sys, "systole T_sys = Tsys0 - ksys/T must be shorter than the "
                                     "beat T = 60/HR")
        activation = ca.if_else(beat_time < t_sys, ca.sin(ca.pi * beat_time / t_sys) ** 2, 0.0)
        c.constraint(period - p["Tas"], "atrial systole Tas must be shorter than the beat "
                                        "T = 60/HR")
        atrial_phase = phase + p["AV_delay"] / period
        atrial_time = (atrial_phase - ca.floor(atrial_phase)) * period
        atrial = ca.if_else(atrial_time < p["Tas"], ca.sin(ca.pi * atrial_time / p["Tas"]) ** 2,
                            0.0)
        c.signal_out("activation", activation)
        c.signal_out("atrial_activation", atrial)
        c.output("atrial_activation", atrial, "1", "atrial activation e_a(t)")
        c.signal_out("phase", phase)
        c.signal_out("beat_time", beat_time)
        c.output("activation", activation, "1", "ventricular activation e(t)")


class Ventricle(Component):
    """The ventricle of the paper's Eq. 1, kept implicit.

        inlet ──▶ [ V, P_v ] ──▶ outlet

    Paper, Eq. 1:  P_v = (V - V_v0) Emax e(t) f(V, dV/dt) + A e^{k P_v} + B e^{-j P_v} + C.
    Reading chosen (the typeset exponents are garbled): the exponential terms are the
    passive end-diastolic pressure-volume curve in the Ursino 1998 parameterisation,
    A(t) (e^{kE V} - 1) with A(t) = P0 (1 - e(t)), B = 0; C is an external (e.g.
    intrathoracic) pressure; the correction is the ejection-rate term
    f = 1 - kR max(-dV/dt, 0). P_v appears on both sides through dV/dt = q_in + q_out,
    which depends on P_v through the valves: the equation is solved as an algebraic
    residual, which makes the model a DAE. The correction acts on a positive active
    pressure only: below the rest volume (V < V0, active term E < 0) it would be a negative
    ventricular resistance kR E, and with an open valve of resistance R the residual's slope
    1 + kR E / R reaches 0, i.e. Eq. 1 has no solution (seen in robustness sweeps as the
    kernel's Newton failing); there E is taken without correction.

        dV/dt = q_in + q_out,   E = (V - V0) Emax e
        0 = P_v - [E - max(E, 0) kR max(-dV/dt, 0) + P0 (1 - e)(exp(kE V) - 1) + C]

    | parameter | unit    | meaning                               |
    |-----------|---------|---------------------------------------|
    | Emax      | mmHg/ml | end-systolic elastance                |
    | V0        | ml      | rest (unstressed) volume V_v0         |
    | P0        | mmHg    | passive curve scale A                 |
    | kE        | 1/ml    | passive curve exponent k              |
    | kR        | s/ml    | ejection-rate correction              |
    | C         | mmHg    | external pressure offset              |

    Signal input `activation` e(t); signal output `pressure` (P_v, mmHg).
    Option `start_volume` (ml).
    Reference: Ferrari (PhD thesis); Ursino 1998, Am J Physiol 275:H1733.
    """

    parameters = (
        ParameterSpec("Emax", "mmHg/ml", "end-systolic elastance", minimum=0.01, maximum=20.0),
        ParameterSpec("V0", "ml", "rest volume", positive=False, minimum=0.0, maximum=300.0),
        ParameterSpec("P0", "mmHg", "passive curve scale", minimum=0.01, maximum=50.0),
        ParameterSpec("kE", "1/ml", "passive curve exponent", minimum=1e-4, maximum=0.2),
        ParameterSpec("kR", "s/ml", "ejection-rate correction", positive=False,
                      minimum=0.0, maximum=0.05),
        ParameterSpec("C", "mmHg", "external pressure offset", positive=False,
                      minimum=-30.0, maximum=30.0),
    )
    options: ClassVar[dict[str, float]] = {"start_volume": 120.0}

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        inlet = c.port("inlet")
        outlet = c.port("outlet")
        activation = c.signal_in("activation", "1")
        volume = c.state("V", "ml", c.options["start_volume"], "ventricular volume")
        pressure = c.algebraic("P_v", "mmHg", start=5.0, description="ventricular pressure")
        volume_rate = inlet.q + outlet.q
        c.der(volume, volume_rate)
        elastic = (volume - p["V0"]) * p["Emax"] * activation
        active = elastic - ca.fmax(elastic, 0.0) * p["kR"] * ca.fmax(-volume_rate, 0.0)
        passive = p["P0"] * (1.0 - activation) * (ca.exp(p["kE"] * volume) - 1.0)
        c.residual(pressure - (active + passive + p["C"]))
        c.residual(inlet.p - pressure)
        c.residual(outlet.p - pressure)
        c.output("P", pressure, "mmHg", "ventricular pressure")
        c.signal_out("pressure", pressure)
        c.holds_blood(volume)
