"""`hemofmu web`: the static page of some scenarios, written into one folder.

    DIR/index.html, page.js, worker.js, model.js, indices.js, plot.js, style.css
                                          the page (static/: hand-written, model-free)
    DIR/site.json                         the scenarios and the index records (manifest.py)
    DIR/modules/IDENTIFIER.js             one WebAssembly module per netlist (build.py)
    DIR/modules/IDENTIFIER.json           its variable table (manifest.module_table)

Any static host serves DIR as it is; the page needs no cross-origin isolation (no threads).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from hemofmu.codegen.build import FmuSpec
from hemofmu.fmu.kernel_fmu import kernel_spec
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import scenario_names
from hemofmu.solve.catalogue import HEART_PHASE
from hemofmu.web.build import cached_module
from hemofmu.web.manifest import index_records, module_table, scenario_record

STATIC = Path(__file__).parent / "static"
MANIFEST = "site.json"


@dataclass(frozen=True)
class SiteModule:
    """One netlist's module: the spec it is built from, the scenarios that run on it."""

    spec: FmuSpec
    scenarios: tuple[str, ...]


def site_modules(models: list[Model]) -> list[SiteModule]:
    """The modules `models` need, one per netlist, in first-use order."""
    modules: dict[str, SiteModule] = {}
    for model in models:
        spec = kernel_spec(model)
        known = modules.get(spec.identifier)
        modules[spec.identifier] = SiteModule(known.spec if known else spec,
                                              (*(known.scenarios if known else ()),
                                               model.scenario.name))
    return list(modules.values())


def write_site(names: list[str], out: Path) -> list[Path]:
    """Write the page of scenarios `names` (default: every scenario) into `out`; returns
    the modules written."""
    models = [load_model(name) for name in (names or scenario_names())]
    modules = site_modules(models)
    (out / "modules").mkdir(parents=True, exist_ok=True)
    written = []
    for module in modules:
        identifier = module.spec.identifier
        target = out / "modules" / f"{identifier}.js"
        shutil.copy(cached_module(module.spec), target)
        (out / "modules" / f"{identifier}.json").write_text(
            json.dumps(module_table(module.spec), indent=1))
        written.append(target)
    site = {"scenarios": [scenario_record(m, kernel_spec(m).identifier) for m in models],
            "indices": index_records([m.dae for m in models]), "heart_phase": HEART_PHASE}
    (out / MANIFEST).write_text(json.dumps(site, indent=1))
    for asset in sorted(STATIC.iterdir()):
        shutil.copy(asset, out / asset.name)
    return written
