"""The netlist: which components exist, how their ports and signals connect (data, not code)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hemofmu.components import REGISTRY
from hemofmu.components.base import Component
from hemofmu.errors import InputError
from hemofmu.model.parameters import read_toml, toml_number

NETLIST_KEYS = {"description", "components", "blocks", "connections", "signals", "outputs",
                "aliases", "inputs", "indices", "study_parameters", "plots"}
BLOCK_KEYS = {"description", "components", "connections", "ports", "signals"}


@dataclass(frozen=True)
class Instance:
    """One component in the flat model: its dotted path, class and options."""

    path: str
    cls: type[Component]
    options: dict[str, float]


@dataclass(frozen=True)
class Netlist:
    """A parsed netlist with every reference resolved to full dotted paths."""

    source: str
    instances: tuple[Instance, ...]
    connections: tuple[tuple[str, ...], ...]
    signals: tuple[tuple[str, str], ...]
    outputs: dict[str, str]
    aliases: dict[str, str]
    inputs: dict[str, tuple[str, float]]
    indices: tuple[str, ...] = ()  # the summary's index groups (hemofmu.solve.indices)
    study_parameters: tuple[str, ...] = ()  # what a global analysis varies by default
    plots: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=dict)  # a run's
    #   figures: NAME -> panel label -> the symbols drawn in it


def _instance(source: str, path: str, raw: object) -> Instance:
    if not isinstance(raw, dict) or "type" not in raw:
        raise InputError(source, path, "a component needs a table with a `type`")
    kind = raw["type"]
    if kind not in REGISTRY:
        raise InputError(source, f"{path}.type", f"unknown component type {kind!r}; "
                         f"known: {', '.join(sorted(REGISTRY))}")
    cls = REGISTRY[kind]
    options = dict(cls.options)
    for key, value in raw.items():
        if key == "type":
            continue
        if key not in cls.options:
            raise InputError(source, f"{path}.{key}", f"unknown option for {kind}")
        options[key] = toml_number(source, f"{path}.{key}", value, "option")
    return Instance(path, cls, options)


def _pairs(source: str, key: str, raw: object, exact: int | None = None) -> list[list[str]]:
    """A list of lists of dotted names (at least 2 each, or exactly `exact`)."""
    if not isinstance(raw, list) or not all(
        isinstance(item, list) and len(item) >= 2 and all(isinstance(s, str) for s in item)
        and (exact is None or len(item) == exact)
        for item in raw
    ):
        shape = "[\"from.output\", \"to.input\"]" if exact == 2 else "[\"a.port\", \"b.port\", ...]"
        raise InputError(source, key, f"expected a list of {shape} lists")
    return raw


def _table(source: str, key: str, raw: object) -> dict:
    """A TOML table, or an InputError naming its key."""
    if not isinstance(raw, dict):
        raise InputError(source, key, f"expected a table, got {type(raw).__name__}")
    return raw


def _check_keys(source: str, key: str, table: dict, allowed: set[str]) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise InputError(source, f"{key}{sorted(unknown)[0]}", "unknown key")


def _inputs(source: str, raw: object) -> dict[str, tuple[str, float]]:
    """`[inputs]`: FMI name -> (open signal input it names, start value)."""
    if not isinstance(raw, dict):
        raise InputError(source, "inputs", "expected a table NAME = {signal = ..., start = ...}")
    inputs = {}
    for name, entry in raw.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("signal"), str):
            raise InputError(source, f"inputs.{name}", "needs signal = \"component.input\"")
        start = toml_number(source, f"inputs.{name}.start", entry.get("start", 0.0), "start")
        inputs[name] = (entry["signal"], start)
    return inputs


def _names(source: str, key: str, raw: object) -> tuple[str, ...]:
    """A list of names (`indices = ["heart", ...]`), each once, in order of appearance."""
    if not isinstance(raw, list) or not all(isinstance(g, str) for g in raw):
        raise InputError(source, key, "expected a list of names")
    return tuple(dict.fromkeys(raw))


def _plots(source: str, raw: object) -> dict[str, dict[str, tuple[str, ...]]]:
    """`[plots.NAME]`: panel label -> list of symbols, per figure NAME.png of a run."""
    figures = {}
    for name, panels in _table(source, "plots", raw).items():
        figures[name] = {label: _names(source, f"plots.{name}.{label}", symbols)
                         for label, symbols in _table(source, f"plots.{name}", panels).items()}
    return figures


def _merge(base: dict, child: dict) -> dict:
    """A netlist that `extends` another: tables are united (child wins), lists appended."""
    merged = dict(base)
    for key, value in child.items():
        if key == "extends":
            continue
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            merged[key] = {**base[key], **value}
        elif isinstance(value, list) and isinstance(base.get(key), list):
            merged[key] = base[key] + value
        else:
            merged[key] = value
    return merged


def _read_netlist_data(path: Path, root: Path, seen: tuple[Path, ...] = ()) -> dict:
    """The netlist's TOML data with its `extends` (a name or a list, relative to models/)
    resolved: the bases merged in order, then this file on top."""
    if path in seen:
        raise InputError(str(path), "extends", "circular extends")
    data = read_toml(path)
    _check_keys(str(path), "", data, NETLIST_KEYS | {"extends"})
    bases = data.get("extends", [])
    merged: dict = {}
    for base in [bases] if isinstance(bases, str) else bases:
        merged = _merge(merged, _read_netlist_data(root / f"{base}.toml", root, (*seen, path)))
    return _merge(merged, data)


def _block_table(source: str, folder: Path, block: str, table: dict) -> dict:
    """A block's table, its `template` (models/blocks/NAME.toml) filled in."""
    _check_keys(source, f"blocks.{block}.", table, BLOCK_KEYS | {"template"})
    if "template" not in table:
        return table
    template_path = folder / "blocks" / f"{table['template']}.toml"
    template = read_toml(template_path)
    _check_keys(str(template_path), "", template, BLOCK_KEYS)
    return {**template, **{k: v for k, v in table.items() if k != "template"}}


def load_netlist(path: Path) -> Netlist:
    """Parse a netlist TOML file into resolved instances and connections."""
    source = str(path)
    data = _read_netlist_data(path, path.parent)
    for key in ("components", "blocks", "outputs", "aliases", "inputs"):
        _table(source, key, data.get(key, {}))
    instances = [_instance(source, name, raw) for name, raw in data.get("components", {}).items()]
    connections: list[tuple[str, ...]] = []
    signals: list[tuple[str, str]] = []
    exposed: dict[str, str] = {}
    for block, raw_table in data.get("blocks", {}).items():
        table = _block_table(source, path.parent, block, _table(source, f"blocks.{block}",
                                                                  raw_table))
        for key in ("components", "ports"):
            _table(source, f"blocks.{block}.{key}", table.get(key, {}))
        for name, raw in table.get("components", {}).items():
            instances.append(_instance(source, f"{block}.{name}", raw))
        for group in _pairs(source, f"blocks.{block}.connections", table.get("connections", [])):
            connections.append(tuple(f"{block}.{ref}" for ref in group))
        for a, b in _pairs(source, f"blocks.{block}.signals", table.get("signals", []), 2):
            signals.append((f"{block}.{a}", f"{block}.{b}"))
        for port, ref in table.get("ports", {}).items():
            exposed[f"{block}.{port}"] = f"{block}.{ref}"
    for group in _pairs(source, "connections", data.get("connections", [])):
        connections.append(tuple(exposed.get(ref, ref) for ref in group))
    signals += [(exposed.get(a, a), exposed.get(b, b))
                for a, b in _pairs(source, "signals", data.get("signals", []), 2)]
    return Netlist(
        source=source,
        instances=tuple(instances),
        connections=tuple(connections),
        signals=tuple(signals),
        outputs=dict(data.get("outputs", {})),
        aliases=dict(data.get("aliases", {})),
        inputs=_inputs(source, data.get("inputs", {})),
        indices=_names(source, "indices", data.get("indices", [])),
        study_parameters=_names(source, "study_parameters", data.get("study_parameters", [])),
        plots=_plots(source, data.get("plots", {})),
    )
