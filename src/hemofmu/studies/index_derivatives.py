"""Exact derivatives of the beat indices with respect to the parameters, per index kind.

Only indices that are smooth functions of the trajectory are differentiated (their records
in hemofmu.solve.catalogue say so: `differentiable`): means and integrals over the beat
(quadratures integrated with the beat, so no output grid enters), and the ventricular
end-diastolic and end-systolic volumes and ejection fractions, taken at the located valve
closures (mitral/tricuspid: end of filling, aortic/pulmonary: end of ejection; the volume's
rate is 0 there, so these are the beat's extrema). Other maxima and minima read from the
output grid (systolic, diastolic and peak pressures), the coronary diastolic share and the
pump's per-beat figures are left out (see NOT_SMOOTH).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.errors import InputError
from hemofmu.model.dae import Dae
from hemofmu.solve.catalogue import CATALOGUE, INDICES, RUN, IndexRecord
from hemofmu.solve.reference import SimulationError
from hemofmu.solve.steady_sensitivity import SteadyStateSensitivity

NOT_SMOOTH = ("maximum or minimum read from the output grid, share or per-pump-beat figure: "
              "left out (not smooth in p)")


@dataclass(frozen=True)
class SmoothIndex:
    """A summary index = factor * (integral of `integrand` over the beat) / T**exponent."""

    key: str
    integrand: ca.SX
    factor: float
    exponent: int

    def value(self, integral: float, period: float) -> float:
        """The index from its integral over the beat and the period T (s)."""
        return self.factor * integral / period ** self.exponent

    def gradient(self, integral: float, d_integral: np.ndarray, period: float,
                 d_period: np.ndarray) -> np.ndarray:
        """d(index)/dp from the integral, the period and their derivatives."""
        e = self.exponent
        return self.factor * (d_integral / period ** e
                              - e * integral * d_period / period ** (e + 1))


@dataclass(frozen=True)
class ValveEventIndex:
    """A volume at the located closure of a valve (EDV, ESV), or (EDV - ESV) / EDV."""

    key: str
    volume: ca.Function  # (x, p) -> (V, dV/dx, dV/dp)
    filling: int | None  # mode index of the valve closing at end-diastole
    ejecting: int | None  # mode index of the valve closing at end-systole

    def at_closure(self, steady: SteadyStateSensitivity, mode: int, largest: bool,
                   directions: np.ndarray) -> tuple[float, np.ndarray]:
        """The volume at the closure of valve `mode` (the largest or smallest if it closes
        more than once) and its total derivative."""
        found = []
        for event, d_state in steady.events:
            if event.before.m[mode] == 1.0 and event.modes_after[mode] == 0.0:
                v, v_x, v_p = (np.asarray(a) for a in self.volume(event.before.x,
                                                                  event.before.p))
                found.append((float(v.item()), (v_x @ d_state + v_p @ directions).ravel()))
        if not found:
            raise SimulationError(f"{self.key}: the valve never closes in the steady beat")
        return (max if largest else min)(found, key=lambda f: f[0])

    def evaluate(self, steady: SteadyStateSensitivity,
                 directions: np.ndarray) -> tuple[float, np.ndarray]:
        """The index and its derivative along `directions`."""
        if self.ejecting is None:
            return self.at_closure(steady, self.filling, True, directions)
        end_systolic, d_end_systolic = self.at_closure(steady, self.ejecting, False,
                                                       directions)
        if self.filling is None:
            return end_systolic, d_end_systolic
        end_diastolic, d_end_diastolic = self.at_closure(steady, self.filling, True,
                                                         directions)
        return 1.0 - end_systolic / end_diastolic, \
            (end_systolic * d_end_diastolic - end_diastolic * d_end_systolic) / end_diastolic**2



def _in_model(record: IndexRecord, dae: Dae) -> bool:
    return record.group == RUN or record.group in dae.index_groups


def valve_event_index(record: IndexRecord, dae: Dae) -> ValveEventIndex | None:
    """The index read at the valve closures of `record`, or None if the model lacks its
    volume or valves (or the volume depends on more than the states and parameters)."""
    volume = signal_expression(dae, record.signals[0])
    filling, ejecting = (dae.symbols.get(s) if s else None for s in record.valve_closure)
    named = [mode for mode, s in zip((filling, ejecting), record.valve_closure, strict=True)
             if s]
    if volume is None or any(mode not in dae.m_names for mode in named) or \
            ca.depends_on(volume, ca.vertcat(dae.z, dae.m, dae.d, dae.t)):
        return None
    function = ca.Function(record.key, [dae.x, dae.p], [volume, ca.jacobian(volume, dae.x),
                                                        ca.jacobian(volume, dae.p)])
    return ValveEventIndex(record.key, function,
                           dae.m_names.index(filling) if filling else None,
                           dae.m_names.index(ejecting) if ejecting else None)


def valve_event_indices(dae: Dae) -> dict[str, ValveEventIndex]:
    """The EDV/ESV/EF indices the model has (volume a function of x and p only)."""
    found = {r.key: valve_event_index(r, dae) for r in INDICES
             if r.valve_closure is not None and _in_model(r, dae)}
    return {key: index for key, index in found.items() if index is not None}


def signal_expression(dae: Dae, name: str) -> ca.SX | None:
    """The expression of an output, state or algebraic by name (None if the model lacks it)."""
    for kind in ("y", "x", "z"):
        names = getattr(dae, f"{kind}_names")
        if name in names:
            return getattr(dae, kind)[names.index(name)]
    return None



def smooth_index(record: IndexRecord, dae: Dae) -> SmoothIndex | None:
    """The index as factor * integral / T**power (the integrand 1 without signals), or None
    if the model lacks a signal or one depends on latched values."""
    expressions = [signal_expression(dae, s) for s in record.signals]
    if any(e is None or ca.depends_on(e, dae.d) for e in expressions):
        return None
    integrand = ca.sum1(ca.vertcat(*expressions)) if expressions else ca.SX(1.0)
    factor, exponent = record.statistic.integral
    return SmoothIndex(record.key, integrand, factor, exponent)


def smooth_indices(dae: Dae) -> dict[str, SmoothIndex]:
    """Every summary index of this model that is a mean or an integral over the beat."""
    found = {r.key: smooth_index(r, dae) for r in INDICES
             if r.statistic is not None and r.statistic.smooth and _in_model(r, dae)}
    return {key: index for key, index in found.items() if index is not None}


Index = SmoothIndex | ValveEventIndex


def available_indices(dae: Dae) -> dict[str, Index]:
    """Every index of this model whose sensitivity is computed."""
    return {**smooth_indices(dae), **valve_event_indices(dae)}


def resolve_indices(dae: Dae, names: list[str]) -> list[Index]:
    """The smooth indices named; an unknown or non-smooth one is an InputError naming it."""
    available = available_indices(dae)
    chosen = []
    for name in names:
        if name not in available:
            known = name in CATALOGUE and CATALOGUE[name].statistic is not None
            raise InputError("--indices", name, NOT_SMOOTH if known else
                             f"unknown index (smooth ones: {', '.join(available)})")
        chosen.append(available[name])
    return chosen
