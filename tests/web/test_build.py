"""The module cache (hemofmu.web.build): one build per key, under the kernel cache's folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.codegen.build import FmuSpec
from hemofmu.fmu.kernel_fmu import kernel_spec
from hemofmu.model import load_model
from hemofmu.web import build


def test_a_module_is_built_once_per_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HEMOFMU_CACHE", str(tmp_path))
    built: list[str] = []

    def fake_compile(spec: FmuSpec, target: Path) -> Path:
        built.append(spec.identifier)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text("// module")
        return target

    monkeypatch.setattr(build, "compile_module", fake_compile)
    normal, lhf, lvad = (kernel_spec(load_model(name)) for name in ("normal", "lhf", "lvad"))
    first = build.cached_module(normal)
    assert build.cached_module(lhf) == first  # same netlist, other values: the same module
    assert build.cached_module(lvad) != first
    assert built == ["hemofmu_circulation", "hemofmu_circulation_lvad"]
    assert first.parent == tmp_path / "web"
    assert first.name == f"hemofmu_circulation-{build.module_digest(normal)[:20]}.js"


def test_the_key_changes_with_the_emcc_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = kernel_spec(load_model("normal"))
    before = build.module_digest(spec)
    monkeypatch.setattr(build, "EMCC_FLAGS", (*build.EMCC_FLAGS, "-g"))
    assert build.module_digest(spec) != before
