"""The vad-bench's design (issue 22 point 4): driver settings times virtual patients, each
patient with its own pump specimen, scored at a few sensor noise levels.

- Driver settings: a seeded Latin hypercube over BPM 40-120 /min, SYS 0.30-0.60, P_max
  150-250 mmHg and P_min -60 to -10 mmHg (the issue's ranges). Fast rates with long
  systoles and weak vacuum fail to fill, short systoles at low P_max fail to empty: such
  settings are in the hypercube, and the truth says which beats did.
- Patients: drawn by the cohort engine (hemofmu.studies.cohort: [patients] distributions and
  the [devices] spread of every LVAD device parameter) around the plant
  models/benches/lvad_driveline.toml (compliant, leaking driveline, polytropic air). Every
  second patient's pump is the rig's specimen: the device values of models/rigs/polvad_rig.toml
  as factors of the modelling values (models/units/polvad.toml), applied to the same-named
  LVAD parameters before the spread, so the spread is centred on the rig's values.
- Noise levels: times the sensor set's RMS noise (1 is the sensor file's own).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from hemofmu.errors import InputError
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import load_scenario, models_root
from hemofmu.studies.cohort import load_distributions

PLANT, PLANT_FOLDER = "lvad_driveline", "benches"
PUMP = "LVAD"
RIG, RIG_FOLDER, MODELLING = "polvad_rig", "rigs", "polvad"  # the rig and its modelling unit
SETTING_NAMES = ("BPM", "SYS", "P_max", "P_min")
SETTING_RANGES = ((40.0, 120.0), (0.30, 0.60), (150.0, 250.0), (-60.0, -10.0))
NOISE_LEVELS = (1.0, 2.0, 4.0)
DEFAULT_DISTRIBUTIONS = "studies/vad_bench_cohort.toml"  # under models/


@dataclass(frozen=True)
class BenchPatient:
    """One virtual patient: index, plant ("bench" or "rig"), the parameter values that make
    it (full names -> values in their units) and its sensor-noise seed."""

    index: int
    plant: str
    values: dict[str, float]
    seed: int


@dataclass(frozen=True)
class BenchDesign:
    """Settings (rows of BPM, SYS, P_max, P_min), patients, noise levels, beats per setting
    (`settle` fed to the estimator but not scored, then `scored`), and the seed."""

    settings: tuple[tuple[float, float, float, float], ...]
    patients: tuple[BenchPatient, ...]
    noise_levels: tuple[float, ...]
    settle: int
    scored: int
    seed: int

    def digest(self) -> str:
        """A hash of the whole design (an output folder holds one design)."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]


def driver_settings(n: int, seed: int) -> tuple[tuple[float, float, float, float], ...]:
    """N driver settings from a seeded Latin hypercube over SETTING_RANGES."""
    if n < 1:
        raise InputError("--settings", str(n), "needs at least one driver setting")
    unit = qmc.LatinHypercube(d=len(SETTING_RANGES), seed=seed).random(n)
    low, high = np.array(SETTING_RANGES).T
    values = qmc.scale(unit, low, high)
    return tuple(tuple(round(float(v), 4) for v in row) for row in values)


def rig_values(plant: Model) -> dict[str, float]:
    """The rig's device values as factors of the modelling unit's, on the plant's LVAD."""
    rig = load_scenario(RIG, folder=RIG_FOLDER)
    modelling = load_model(MODELLING, folder="units")
    values = {}
    for key, entry in rig.overrides.items():
        base = float(modelling.parameters[modelling.dae.p_names.index(key)])
        name = f"{PUMP}.{key.split('.', 1)[1]}"
        values[name] = float(plant.parameters[plant.dae.p_names.index(name)]) * entry.value / base
    return values


@cache
def plant_centres() -> dict[str, Model]:
    """The plants the patients' specimens are drawn around: "bench" and "rig" (loaded once)."""
    plant = load_model(PLANT, folder=PLANT_FOLDER)
    return {"bench": plant, "rig": plant.with_values(rig_values(plant))}


def bench_patients(n: int, distributions: Path, seed: int) -> tuple[BenchPatient, ...]:
    """N patients, alternately on the bench plant and the rig's specimen (module docstring;
    the spread covers every device parameter the rig changes, so the drawn values hold the
    rig's centre)."""
    if n < 1:
        raise InputError("--patients", str(n), "needs at least one patient")
    centres = plant_centres()
    rng = np.random.default_rng(seed)
    patients = []
    for index in range(n):
        kind = "bench" if index % 2 == 0 else "rig"
        centre = centres[kind]
        drawn = {d.name: float(d.draw(rng, 1)[0])
                 for d in load_distributions(centre, distributions)}
        patients.append(BenchPatient(index, kind, drawn, seed * 1000 + index))
    return tuple(patients)


def bench_design(settings: int = 60, patients: int = 24, noise_levels: tuple[float, ...] =
                 NOISE_LEVELS, settle: int = 2, scored: int = 4, seed: int = 1,
                 distributions: Path | None = None) -> BenchDesign:
    """The design: `settings` driver settings times `patients` patients, `settle` + `scored`
    pump beats per setting, at each noise level."""
    if settle < 1 or scored < 1:
        raise InputError("--beats", f"{settle}+{scored}", "needs at least one settling and "
                                                           "one scored beat per setting")
    if not noise_levels or any(not (level >= 0.0) for level in noise_levels):
        raise InputError("--noise", str(noise_levels), "expected noise levels >= 0")
    path = distributions or models_root() / DEFAULT_DISTRIBUTIONS
    return BenchDesign(driver_settings(settings, seed), bench_patients(patients, path, seed),
                       tuple(float(v) for v in noise_levels), settle, scored, seed)
