"""The per-beat estimator (issue 22 point 3) on pump plants seen through the driver's sensors:
the start-up manoeuvre, then beats over a design of driver settings, each beat's estimate
against the pump monitor's truth. Not the issue's point-4 cohort (60 settings x 20 patients,
`vad-bench`): a check of the method on plants that differ from its model, the default plant
(one resistor, isothermal), the bench plant (compliant, leaking driveline, polytropic air)
and the rig plant, each also with its device parameters drawn within ±20 %.

    python benchmarks/bench_beat_estimator.py [--out benchmarks/estimator_results]
        [--beats 6] [--settings 24] [--spread 2] [--noise 1 2 4]
        [--plants polvad polvad_bench_plant polvad_rig]

Settings: the hand-picked SETTINGS (full beats, short systoles, weak vacuum, fast rates,
settings that fail to fill or to empty) and `--settings` more drawn uniformly over BPM
40-120, SYS 0.30-0.60, P_max 150-250 mmHg, P_min -60 to -10 mmHg (seeded). Each plant is
recorded once (estimator_recording) and scored at every noise level (estimator_scoring).
Also reported: `excursion_floor`, the same stroke-volume error statistics for the true
chamber volume's excursion in each beat (what any chamber-volume method would score at
best: blood passing straight through while both valves are open is not in the excursion).
Writes bench_beat_estimator.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from estimator_recording import Recording, Setting, record
from estimator_scoring import detection, scored_beats, stroke_errors, summary

from hemofmu.vad.sensor_set import sensor_set

PLANTS = (("units", "polvad"), ("units", "polvad_bench_plant"), ("rigs", "polvad_rig"))
SETTINGS: tuple[Setting, ...] = (
    (70.0, 0.45, 200.0, -40.0), (95.0, 0.55, 200.0, -40.0), (120.0, 0.3, 250.0, -60.0),
    (60.0, 0.35, 150.0, -10.0), (100.0, 0.4, 180.0, -25.0), (50.0, 0.5, 220.0, -50.0),
    (110.0, 0.5, 160.0, -30.0), (80.0, 0.3, 240.0, -20.0), (120.0, 0.6, 200.0, -10.0),
    (120.0, 0.3, 150.0, -60.0), (90.0, 0.4, 160.0, -15.0), (40.0, 0.3, 150.0, -10.0),
    (75.0, 0.5, 250.0, -60.0), (105.0, 0.45, 230.0, -45.0), (65.0, 0.6, 170.0, -35.0),
    (85.0, 0.35, 210.0, -55.0))
RANGES = ((40.0, 120.0), (0.30, 0.60), (150.0, 250.0), (-60.0, -10.0))


def design(drawn: int, seed: int = 7) -> list[Setting]:
    """SETTINGS and `drawn` more, uniform over RANGES (rounded to the driver's steps)."""
    rng = np.random.default_rng(seed)
    extra = [tuple(round(float(rng.uniform(lo, hi)), 2) for lo, hi in RANGES)
             for _ in range(drawn)]
    return [*SETTINGS, *extra]


def excursion_floor(recording: Recording) -> dict:
    """Stroke-volume error statistics of the true chamber volume's excursion per beat."""
    rows, t = [], recording.time
    for before, beat in zip(recording.beats[1:-1], recording.beats[2:], strict=True):
        if beat["startup"]:
            continue
        volume = recording.volume[(t > before["end"]) & (t <= beat["end"])]
        low = int(np.argmin(volume))
        excursion = float(volume[:low + 1].max() - volume[low])
        rows.append({"stroke": beat["stroke"], "estimate": _Excursion(excursion)})
    relative, _ = stroke_errors(rows)
    return {"median": float(np.median(relative)), "p95": float(np.percentile(relative, 95))}


class _Excursion:
    """A stand-in estimate carrying only a stroke volume (ml)."""

    def __init__(self, stroke: float) -> None:
        self.reading = type("Reading", (), {"stroke_volume": stroke})()


def pooled(all_rows: list[dict]) -> dict:
    """Detection and stroke-volume error over every plant's beats together."""
    relative, small = stroke_errors(all_rows)
    return {"beats": len(all_rows), "full_fill": detection(all_rows, "fill"),
            "full_empty": detection(all_rows, "empty"),
            "stroke_error_median": float(np.median(relative)),
            "stroke_error_p95": float(np.percentile(relative, 95)),
            "stroke_error_ml_under_20ml_p95": float(np.percentile(small, 95)) if small else None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/estimator_results"))
    parser.add_argument("--beats", type=int, default=6, help="beats per setting")
    parser.add_argument("--settings", type=int, default=24, help="drawn settings")
    parser.add_argument("--spread", type=int, default=2,
                        help="specimens per plant with device parameters within ±20 %%")
    parser.add_argument("--plants", nargs="*", default=[name for _, name in PLANTS])
    parser.add_argument("--noise", type=float, nargs="*", default=[1.0],
                        help="noise levels, times the sensor set's RMS noise")
    args = parser.parse_args()
    sensors, settings = sensor_set("polpdu_driver"), design(args.settings)
    specimens = [(folder, name, spread, seed) for folder, name in PLANTS if name in args.plants
                 for spread, seed in [(0.0, 1)] + [(0.2, 10 + k) for k in range(args.spread)]]
    report: dict = {"settings": settings, "beats_per_setting": args.beats, "plants": {}}
    recordings = []
    for folder, name, spread, seed in specimens:
        start = time.perf_counter()
        recordings.append(record(folder, name, settings, args.beats, spread, seed))
        print(f"recorded {name} spread {spread} seed {seed}: "
              f"{time.perf_counter() - start:.1f} s", flush=True)
    for noise in args.noise:
        every = []
        for (_, name, spread, seed), recording in zip(specimens, recordings, strict=True):
            key = f"{name}" + (f"@spread{spread:g}#{seed}" if spread else "")
            key += f"@noise{noise:g}" if noise != 1.0 else ""
            start = time.perf_counter()
            constants, rows = scored_beats(recording, sensors, seed=1, noise=noise)
            report["plants"][key] = summary(constants, rows)
            report["plants"][key]["excursion_floor"] = excursion_floor(recording)
            report["plants"][key]["devices"] = recording.devices
            report["plants"][key]["wall_s"] = round(time.perf_counter() - start, 1)
            every += rows
            print(key, json.dumps({k: v for k, v in report["plants"][key].items()
                                   if k != "devices"}), flush=True)
        report[f"all@noise{noise:g}"] = pooled(every)
        print(f"all@noise{noise:g}", json.dumps(report[f"all@noise{noise:g}"]), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_beat_estimator.json").write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
