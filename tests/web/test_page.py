"""The page in headless Chromium, served by a local static server (hemofmu.web.browser).

The fast tier builds the modules of `normal` and `lvad` only (two netlists); the slow tier
loads every scenario. Skipped, naming what is missing, where Chromium, chromedriver, emcc or
selenium is absent (`.ci/run` installs them on the CI machine).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hemofmu.codegen.variables import SETTINGS
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.model.scenarios import scenario_names
from hemofmu.web.browser import Page, missing_tools, open_page
from hemofmu.web.site import write_site

pytestmark = pytest.mark.skipif(bool(missing_tools()),
                                reason=f"the browser test needs {', '.join(missing_tools())}")
# agreement with the native FMU: 100 times the Newton tolerance, relative (issue 25)
AGREEMENT = 100 * SETTINGS["solver.tolerance"].start


@pytest.fixture(scope="module")
def page(site: Path) -> Iterator[Page]:
    with open_page(site) as opened:
        yield opened


def native_rows(scenario: str, names: list[str], duration: float, interval: float
                ) -> np.ndarray:
    """`names` on the grid of `interval` s over `duration` s, from the native FMU."""
    model = load_model(scenario)
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model))
    try:
        rows = [runner.get(names)]
        for k in range(1, round(duration / interval) + 1):
            runner.step_to(k * interval)
            rows.append(runner.get(names))
    finally:
        runner.close()
    return np.array(rows)


def test_normal_agrees_with_the_native_fmu_for_10_s(page: Page) -> None:
    page.call("load", "normal")
    page.call("pause")
    loaded = page.call("load", "normal")  # from t = 0 s again, paused
    names = [n for n in loaded["names"] if n != "phi_heart"] + ["phi_heart"]
    run = page.call("simulate", 10.0, 0.01, names)
    browser = np.array(run["rows"])
    native = native_rows("normal", names, 10.0, 0.01)
    assert browser.shape == native.shape == (1001, len(names))
    # relative to each signal's size over the run (a flow passes through 0)
    scale = np.max(np.abs(native), axis=0)
    worst = np.max(np.abs(browser - native) / scale, axis=0)
    assert np.max(worst) <= AGREEMENT, dict(zip(names, worst, strict=True))
    assert run["t"][-1] == pytest.approx(10.0)


def beat_period_after(page: Page, heart_rate: str) -> float:
    """Type a heart rate into the HR control, then the period (s) of a beat that starts
    after it took effect."""
    driver = page.driver
    field = driver.find_element("id", "set-HR")
    driver.execute_script("arguments[0].value = arguments[1];"
                          "arguments[0].dispatchEvent(new Event('change'))", field, heart_rate)
    changed_at = page.call("time")
    page.call("run", "fast")
    for _ in range(200):
        beat = page.call("beat")
        if beat and beat["start"] > changed_at + 0.1:
            return beat["end"] - beat["start"]
        time.sleep(0.05)
    raise AssertionError("no complete beat after the change")


def test_the_heart_rate_control_changes_the_beat_period(page: Page) -> None:
    page.call("load", "normal")
    # the page lands a sample on each beat's end: the period is exact
    assert beat_period_after(page, "100") == pytest.approx(0.6, abs=1e-9)
    assert beat_period_after(page, "70") == pytest.approx(60 / 70, abs=1e-9)


def test_switching_to_lvad_starts_the_pump(page: Page) -> None:
    from selenium.webdriver.support.ui import Select

    page.call("load", "normal")
    Select(page.driver.find_element("id", "scenario")).select_by_value("lvad")
    for _ in range(100):
        if page.call("scenario") == "lvad":
            break
        time.sleep(0.05)
    page.call("pause")
    run = page.call("simulate", 3.0, 0.005, ["Q_out", "LVAD.monitor.onsets", "P_pn"])
    q_out, onsets, p_pn = np.array(run["rows"]).T
    assert q_out.max() > 50.0  # ml/s: the pump ejects
    assert onsets[-1] >= 3  # pump beats at 70 bpm in 3 s
    assert p_pn.max() == pytest.approx(200.0, rel=0.05)


def test_a_bad_value_is_reported_and_the_page_keeps_running(page: Page) -> None:
    page.call("load", "normal")
    driver = page.driver
    field = driver.find_element("id", "set-HR")
    for text, expected in (("400", "above its limit 300"), ("", "is not a number")):
        driver.execute_script("arguments[0].value = arguments[1];"
                              "arguments[0].dispatchEvent(new Event('change'))", field, text)
        for _ in range(50):
            if expected in page.call("status"):
                break
            time.sleep(0.05)
        assert expected in page.call("status")
    before = page.call("time")
    page.call("load", "normal")
    after = page.call("simulate", 0.5, 0.01, ["P_as"])
    assert before > 0 and np.all(np.isfinite(after["rows"]))


@pytest.mark.slow
def test_every_scenario_runs_in_the_page_with_its_events(tmp_path: Path) -> None:
    names = scenario_names()
    write_site(names, tmp_path)
    with open_page(tmp_path) as page:
        for name in names:
            loaded = page.call("load", name)
            page.call("pause")
            events = loaded["scenario"]["events"]
            duration = max([2.0, *(e["time"] + 0.5 for e in events)])
            watched = ["P_as", *dict.fromkeys(e["name"] for e in events)]
            run = page.call("simulate", duration, 0.05, watched)
            rows = np.array(run["rows"])
            assert np.all(np.isfinite(rows)), name
            for event in events:  # the scenario's timed events, applied by the page
                assert rows[-1, watched.index(event["name"])] == event["value"], name
            page.call("run", "fast")  # the page's own stepping: beats and their indices
            time.sleep(0.7)
            page.call("pause")
            assert "stopped" not in page.call("status"), (name, page.call("status"))
            beat = page.call("beat")
            assert beat and np.isfinite(beat["values"]["cardiac_output_l_min"]), name
        assert not page.errors()


def test_a_blood_volume_change_restarts_the_run_and_says_so(page: Page) -> None:
    page.call("load", "normal")
    page.call("run", "fast")
    time.sleep(1.0)
    assert page.call("time") > 1.0
    field = page.driver.find_element("id", "set-blood_volume")
    page.driver.execute_script("arguments[0].value = '5400';"
                               "arguments[0].dispatchEvent(new Event('change'))", field)
    for _ in range(50):
        if "restarted" in page.call("status"):
            break
        time.sleep(0.05)
    assert "blood_volume = 5400 ml: the run restarted from 0 s" in page.call("status")
    page.call("pause")
    assert page.call("simulate", 0.01, 0.01, ["V_total"])["rows"][0][0] == \
        pytest.approx(5400.0, rel=1e-9)


def test_the_csv_download_holds_the_recorded_run(page: Page) -> None:
    loaded = page.call("load", "lvad")
    page.call("run", "fast")
    time.sleep(1.0)
    page.call("pause")
    answer = page.call("csv")
    header, *rows = answer["text"].splitlines()
    assert answer["name"] == "lvad.csv"
    assert header.split(",") == ["time", *loaded["names"]]
    times = np.array([float(row.split(",")[0]) for row in rows])
    assert len(rows) > 100 and times[0] == 0.0
    # the 5 ms grid, and a sample at each beat end between (75 bpm: on the grid)
    assert np.all(np.diff(times) > 0) and np.all(np.diff(times) <= 0.005 + 1e-12)
    grid = np.round(times / 0.005) * 0.005
    assert np.max(np.abs(times - grid)) < 1e-9
