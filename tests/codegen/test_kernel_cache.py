"""The kernel cache and `--set`: one kernel per netlist, reused until the equations change,
parameters set at run time, and `--set NAME=VALUE[UNIT]` checked before anything runs."""

from __future__ import annotations

import dataclasses
import json
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmpy
import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.codegen import build
from hemofmu.codegen.build import FmuSpec, fmu_guid, runtime_sources
from hemofmu.codegen.cache import cache_folder, cached_fmu, cached_kernels, clear_cache, kernel_key
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.dae import Dae
from hemofmu.model.scenarios import UNITS
from hemofmu.run.settings import parse_settings


@pytest.fixture
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("HEMOFMU_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def spec_of(dae: Dae, values: np.ndarray) -> FmuSpec:
    """A co-simulation kernel spec named k."""
    return FmuSpec(dae, values, "k", "kernel k", ("cs",))


def test_the_key_follows_the_equations_not_the_values() -> None:
    lvad, start, normal = (load_model(n) for n in ("lvad", "lvad_start", "normal"))
    assert not (lvad.parameters == start.parameters).all()
    assert kernel_key(spec_of(lvad.dae, lvad.parameters)) == \
        kernel_key(spec_of(start.dae, start.parameters))
    assert kernel_key(spec_of(lvad.dae, lvad.parameters)) != \
        kernel_key(spec_of(normal.dae, normal.parameters))


def test_the_guid_is_the_key_then_a_digest_of_the_start_values() -> None:
    lvad, start = (load_model(n) for n in ("lvad", "lvad_start"))
    guids = [fmu_guid(spec_of(m.dae, m.parameters)).strip("{}").replace("-", "")
             for m in (lvad, start, lvad)]
    assert guids[0] != guids[1] and guids[0] == guids[2]
    assert all(g[:20] == kernel_key(spec_of(lvad.dae, lvad.parameters)) for g in guids)


def test_another_compiler_gives_another_key(monkeypatch: pytest.MonkeyPatch) -> None:
    normal = load_model("normal")
    spec = spec_of(normal.dae, normal.parameters)
    assert build.compiler_version().startswith("gcc ")
    key = kernel_key(spec)
    monkeypatch.setattr(build, "compiler_version", lambda: "gcc 0.0.1")
    assert kernel_key(spec) != key


def test_builds_of_one_kernel_at_once_leave_one_whole_fmu(private_cache: Path) -> None:
    unit = load_model("coronary", folder=UNITS)
    spec = spec_of(unit.dae, unit.parameters)
    out = private_cache / "coronary.fmu"
    with ThreadPoolExecutor(max_workers=2) as pool:
        built = list(pool.map(lambda _: build.build_fmu(spec, out), range(2)))
    assert built == [out, out] and sorted(private_cache.iterdir()) == [out]
    assert fmpy.read_model_description(str(out)).guid == fmu_guid(spec)


def described(dae: Dae, text: str) -> Dae:
    """`dae` with its first described variable's description replaced by `text`."""
    name = next(iter(dae.descriptions))
    return dataclasses.replace(dae, descriptions=dae.descriptions | {name: text})


def test_a_changed_description_builds_a_new_kernel_whose_guid_is_its_key(
        private_cache: Path) -> None:
    unit = load_model("coronary", folder=UNITS)
    first = cached_fmu(spec_of(unit.dae, unit.parameters))
    renamed = spec_of(described(unit.dae, "an edited description"), unit.parameters)
    second = cached_fmu(renamed)
    assert second != first and cached_kernels() == sorted([first, second])
    with zipfile.ZipFile(second) as fmu:
        xml = fmu.read("modelDescription.xml").decode()
        sources = {Path(n).name for n in fmu.namelist() if n.startswith("sources/")}
    assert 'description="an edited description"' in xml
    key = kernel_key(renamed)
    guid = fmpy.read_model_description(str(second)).guid
    assert guid.strip("{}").replace("-", "")[:20] == key and second.stem.endswith(key)
    assert {p.name for p in runtime_sources(2)} <= sources  # the FMI 2.0 layer and the solver
    assert not any(name.startswith("hm_fmi3") for name in sources)


def test_a_kernel_is_built_once_and_cleared(private_cache: Path) -> None:
    unit = load_model("coronary", folder=UNITS)
    first = kernel_fmu(unit)
    assert first.parent == cache_folder() == private_cache
    built = first.stat().st_mtime_ns
    assert kernel_fmu(unit.with_values({"R_ven": 5.0})) == first
    assert first.stat().st_mtime_ns == built
    assert cached_kernels() == [first]
    assert clear_cache() == 1 and not first.exists()


def test_settings_resolve_names_units_and_solver_settings() -> None:
    dae = load_model("normal").dae
    changes, solver = parse_settings(["HR=90", "mitral_valve.R_open=0.003 mmHg*s/ml",
                                      "LH.ventricle.Emax=2[mmHg/ml]", "solver.tolerance=1e-7"],
                                     dae)
    assert changes == {"pacemaker.HR": 90.0, "LH.mitral_valve.R_open": 0.003,
                       "LH.ventricle.Emax": 2.0}
    assert solver == {"solver.tolerance": 1e-7}


@pytest.mark.parametrize(("item", "named", "word"), [
    ("nonsense=1", "nonsense", "unknown"),
    ("ventricle.Emax=2", "ventricle.Emax", "ambiguous"),
    ("HR=fast", "HR", "NAME=VALUE"),
    ("HR=90 mmHg", "pacemaker.HR", "unit"),
    ("solver.tolerance=1e-6", "solver.tolerance", "reference solver"),
    ("solver.step_min=0.01", "solver.step_min", "above solver.step_max"),
])
def test_bad_settings_are_one_message_naming_them(item: str, named: str, word: str,
                                                  capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    extra = ["--solver", "reference"] if word == "reference solver" else []
    out = tmp_path / "out"
    assert main(["simulate", "normal", "--duration", "1", "--set", item, *extra,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and word in err[0], err
    assert not out.exists()


def test_set_changes_the_run(tmp_path: Path) -> None:
    out = tmp_path / "fast"
    assert main(["simulate", "normal", "--duration", "2.4", "--set", "HR=100",
                 "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["heart_rate_bpm"] == \
        pytest.approx(100.0)
