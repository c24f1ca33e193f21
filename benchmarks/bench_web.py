"""WebAssembly against native, side by side in one run, and the page's time per frame.

For `normal` and `lvad`: the native FMU (gcc, through fmpy's FMU2Slave) and the WebAssembly
module of the same sources (emcc, in node through the page's own API, static/node_runner.js)
each simulate SIMULATED seconds from t = 0 s, in one communication step and on the page's
5 ms grid, round after round in turn (so a busy phase of the shared machine hits both).
Figures are solver steps per wall second (both take the same steps: the counts are
recorded), medians over the rounds with min and max, and the ratio native / WebAssembly
(median of the per-round ratios). The module's first run in a fresh node process also
holds V8's compilation of the WebAssembly functions on their first call; it is reported
apart ("cold"), the rest are the repeats after it. Then the page in headless Chromium: the
mean time to draw one animation frame (waveforms, PV loop, beat table) while the scenario
runs in real time, and its speed when it runs as fast as it goes.

    python benchmarks/bench_web.py [--out benchmarks/web_results] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.web.browser import open_page
from hemofmu.web.build import EMCC_FLAGS, emcc_version
from hemofmu.web.site import write_site

SCENARIOS = ("normal", "lvad")
SIMULATED = 60.0  # s per timing
GRIDS = {"one_step": 0.0, "page_grid_5ms": 0.005}  # communication steps (0: one doStep)
NODE_REPEATS = 3  # runs per node process: the first cold, the others warm
FRAME_SECONDS = 5.0  # s of real-time running before the frame time is read


def native_run(scenario: str, interval: float) -> tuple[float, float]:
    """(wall s of the stepping, solver steps) of the native FMU over SIMULATED s."""
    model = load_model(scenario)
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model))
    count = round(SIMULATED / interval) if interval else 1
    start = time.perf_counter()
    for k in range(1, count + 1):
        runner.step_to(SIMULATED if k == count else k * interval)
    wall = time.perf_counter() - start
    steps = float(runner.get(["solver.steps"])[0])
    runner.close()
    return wall, steps


def wasm_runs(site: Path, scenario: str, interval: float) -> tuple[list[float], float]:
    """(wall s of each of NODE_REPEATS runs in one node process, solver steps of one)."""
    found = subprocess.run(["node", str(site / "node_runner.js"), str(site), scenario,
                            str(SIMULATED), str(interval), str(NODE_REPEATS)],
                           capture_output=True, text=True, check=True)
    answer = json.loads(found.stdout)
    return answer["walls"], answer["values"]["solver.steps"]


def figures(walls: list[float], steps: float) -> dict[str, float]:
    """Steps per wall second: median, min, max over runs."""
    speeds = [steps / wall for wall in walls]
    return {"steps_per_s": statistics.median(speeds), "min": min(speeds), "max": max(speeds),
            "x_real_time": statistics.median(SIMULATED / wall for wall in walls),
            "runs": len(walls)}


def compare(site: Path, scenario: str, interval: float, rounds: int) -> dict:
    """Native and WebAssembly in turn, `rounds` times."""
    native, cold, warm, ratios, steps = [], [], [], [], {}
    for _ in range(rounds):
        wall, steps["native"] = native_run(scenario, interval)
        walls, steps["wasm"] = wasm_runs(site, scenario, interval)
        native.append(wall)
        cold.append(walls[0])
        warm += walls[1:]
        ratios.append(statistics.median(walls[1:]) / wall)
    return {"solver_steps": steps, "native": figures(native, steps["native"]),
            "wasm_warm": figures(warm, steps["wasm"]), "wasm_cold": figures(cold, steps["wasm"]),
            "native_over_wasm_warm": statistics.median(ratios),
            "native_over_wasm_cold": statistics.median(c / n for c, n in zip(cold, native,
                                                                              strict=True))}


def page_figures(site: Path) -> dict[str, dict[str, float]]:
    """Per scenario, in headless Chromium: the mean draw time per animation frame (ms) while
    it runs in real time, then the page's speed "as fast as it goes" (x real time: simulated
    over wall seconds, the worker's stepping with its sampling, beat indices and posting)."""
    found = {}
    with open_page(site) as page:
        for scenario in SCENARIOS:
            page.call("load", scenario)
            page.call("run", "1")
            time.sleep(FRAME_SECONDS)
            frame = page.call("frameTime")
            start, began = page.call("time"), time.perf_counter()
            page.call("run", "fast")
            time.sleep(FRAME_SECONDS)
            fast = (page.call("time") - start) / (time.perf_counter() - began)
            found[scenario] = {"frame_ms": frame, "fast_x_real_time": fast}
    return found


def main() -> None:
    """Run the comparison and write bench_web.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/web_results")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    results: dict = {"machine": platform.platform(), "processor": platform.processor(),
                     "emcc": emcc_version(), "emcc_flags": list(EMCC_FLAGS),
                     "node": subprocess.run(["node", "--version"], capture_output=True,
                                            text=True, check=True).stdout.strip(),
                     "simulated_s": SIMULATED, "scenarios": {}}
    with tempfile.TemporaryDirectory(prefix="hemofmu-bench-web-") as scratch:
        site = Path(scratch)
        write_site(list(SCENARIOS), site)
        for scenario in SCENARIOS:
            results["scenarios"][scenario] = {
                grid: compare(site, scenario, interval, args.rounds)
                for grid, interval in GRIDS.items()}
            print(scenario, json.dumps(results["scenarios"][scenario]["one_step"], indent=1))
        results["page"] = page_figures(site)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_web.json").write_text(json.dumps(results, indent=1) + "\n")
    print("page", results["page"], f"wrote {out / 'bench_web.json'}")


if __name__ == "__main__":
    main()
