"""Flattening: component scopes + netlist connections -> one frozen, torn `Dae`."""

from __future__ import annotations

import casadi as ca

from hemofmu.components.base import ParameterSpec, Scope, Variable
from hemofmu.dae import Dae
from hemofmu.errors import InputError
from hemofmu.netlist import Netlist
from hemofmu.tearing import tear

BLOOD_VOLUME = ParameterSpec("blood_volume", "ml", "total blood volume", tunable=False)


def _build_scopes(netlist: Netlist, time: ca.SX) -> list[Scope]:
    scopes = []
    for inst in netlist.instances:
        scope = Scope(inst.path, time, inst.options)
        values = {spec.name: scope.param(spec) for spec in inst.cls.parameters}
        inst.cls().equations(scope, values)
        scopes.append(scope)
    return scopes


def _nodes(connections: tuple[tuple[str, ...], ...]) -> list[list[str]]:
    """Merge connection groups that share a port into nodes (union-find)."""
    parent: dict[str, str] = {}

    def root(ref: str) -> str:
        while parent.setdefault(ref, ref) != ref:
            ref = parent[ref]
        return ref

    for group in connections:
        for ref in group[1:]:
            parent[root(ref)] = root(group[0])
    nodes: dict[str, list[str]] = {}
    for ref in parent:
        nodes.setdefault(root(ref), []).append(ref)
    return list(nodes.values())


def _node_equations(netlist: Netlist, scopes: list[Scope]) -> list[ca.SX]:
    """Equal pressures and zero flow sum at every node; every port must be connected."""
    ports = {f"{s.path}.{name}": port for s in scopes for name, port in s.ports.items()}
    equations = []
    nodes = _nodes(netlist.connections)
    for node in nodes:
        for ref in node:
            if ref not in ports:
                raise InputError(netlist.source, ref, "no such port in the netlist")
        members = [ports[ref] for ref in node]
        equations += [member.p - members[0].p for member in members[1:]]
        equations.append(sum((member.q for member in members), ca.SX(0)))
    unconnected = sorted(set(ports) - {ref for node in nodes for ref in node})
    if unconnected:
        raise InputError(netlist.source, unconnected[0], "port is not connected")
    return equations


def _signal_substitution(netlist: Netlist, scopes: list[Scope]) -> tuple[list[ca.SX],
                                                                          list[ca.SX],
                                                                          list[Variable]]:
    """Input symbols, the output expressions they take, and the inputs left open (model u)."""
    outputs = {f"{s.path}.{name}": expr for s in scopes for name, expr in s.signal_outputs.items()}
    inputs = {var.name: var for s in scopes for var in s.signal_inputs.values()}
    targets, values = [], []
    for source, target in netlist.signals:
        if source not in outputs:
            raise InputError(netlist.source, source, "no such signal output")
        if target not in inputs:
            raise InputError(netlist.source, target, "no such signal input")
        targets.append(inputs.pop(target).symbol)
        values.append(outputs[source])
    return targets, values, list(inputs.values())


def _input_names(netlist: Netlist, open_inputs: list[Variable]) -> tuple[tuple[str, ...],
                                                                         tuple[float, ...]]:
    """Model input names (renamed by the netlist's [inputs]) and their start values."""
    renamed = {signal: (name, start) for name, (signal, start) in netlist.inputs.items()}
    known = {v.name for v in open_inputs}
    for signal in renamed:
        if signal not in known:
            raise InputError(netlist.source, f"inputs.{renamed[signal][0]}",
                             f"{signal!r} is not an unconnected signal input")
    pairs = [renamed.get(v.name, (v.name, 0.0)) for v in open_inputs]
    return tuple(n for n, _ in pairs), tuple(s for _, s in pairs)


def _start_state(scopes: list[Scope], x: ca.SX, blood_volume: ca.SX) -> ca.SX:
    """Start values, then the blood-volume deficit shared by compliances in proportion to C.

    Only for models with compliances (`holds_blood` with a fill weight); an open-loop unit
    starts from its components' start values and has no `blood_volume` parameter.
    """
    starts = ca.vertcat(*[v.start for s in scopes for v in s.states])
    volumes = sum((v for s in scopes for v in s.blood_volume), ca.SX(0))
    offsets = [0]
    for s in scopes:
        offsets.append(offsets[-1] + len(s.states))
    weights = ca.SX.zeros(x.numel())
    for k, s in enumerate(scopes):
        for index, weight in s.fill_weights:
            weights[offsets[k] + index] = weight
    deficit = blood_volume - ca.substitute(volumes, x, starts)
    return starts + weights * deficit / ca.sum1(weights)


def flatten(netlist: Netlist) -> Dae:
    """Build the flat hybrid DAE of a netlist: the one place where equations are gathered."""
    time = ca.SX.sym("time")
    scopes = _build_scopes(netlist, time)
    states = [v for s in scopes for v in s.states]
    algebraics = [v for s in scopes for v in s.algebraics]
    modes = [v for s in scopes for v in s.modes]
    x = ca.vertcat(*[v.symbol for v in states])
    z_all = ca.vertcat(*[v.symbol for v in algebraics])
    m = ca.vertcat(*[v.symbol for v in modes])
    targets, values, open_inputs = _signal_substitution(netlist, scopes)
    u = ca.vertcat(*[v.symbol for v in open_inputs])
    specs = {f"{s.path}.{spec.name}": spec for s in scopes for spec in s.parameter_specs}
    p_syms = [sym for s in scopes for sym in s.parameters.values()]
    distributes = any(s.fill_weights for s in scopes)
    blood_volume = ca.SX.sym(BLOOD_VOLUME.name)
    if distributes:
        specs[BLOOD_VOLUME.name] = BLOOD_VOLUME
        p_syms.append(blood_volume)
    p = ca.vertcat(*p_syms)

    def connect_signals(expr: ca.SX) -> ca.SX:
        for _ in range(len(targets) + 1):
            if not targets or not ca.depends_on(expr, ca.vertcat(*targets)):
                return expr
            expr = ca.substitute(expr, ca.vertcat(*targets), ca.vertcat(*values))
        raise InputError(netlist.source, "signals", "signal connections form a loop")

    residuals = [r for s in scopes for r in s.residuals] + _node_equations(netlist, scopes)
    if len(residuals) != z_all.numel():
        raise InputError(netlist.source, "-", f"{len(residuals)} algebraic equations for "
                         f"{z_all.numel()} algebraic variables")
    residuals = [connect_signals(r) for r in residuals]
    torn = tear(residuals, z_all, [v.is_port for v in algebraics])
    z = ca.vertcat(*[z_all[j] for j in torn.kept])
    eliminated = ca.vertcat(*[torn.eliminated[j] for j in sorted(torn.eliminated)])
    eliminated_syms = ca.vertcat(*[z_all[j] for j in sorted(torn.eliminated)])

    def resolve(expr: ca.SX) -> ca.SX:
        return ca.substitute(connect_signals(expr), eliminated_syms, eliminated)

    named = {v.name: v.symbol for v in states + algebraics}
    named.update({name: expr for s in scopes for name, expr, _ in s.outputs})
    units = {v.name: v.unit for v in states + algebraics + modes + open_inputs}
    units.update({name: unit for s in scopes for name, _, unit in s.outputs})
    y_names, y_exprs = [], []
    for symbol, path in netlist.outputs.items():
        if path not in named:
            raise InputError(netlist.source, f"outputs.{symbol}", f"no variable named {path!r}")
        y_names.append(symbol)
        y_exprs.append(named[path])
        units[symbol] = units[path]
    state_names = {v.name for v in states}
    for s in scopes:
        for name, expr, _ in s.outputs:
            if name in state_names:
                raise InputError(netlist.source, name, "a component output has the name of a "
                                 "state (states are recorded already)")
            y_names.append(name)
            y_exprs.append(expr)
    y_names.append("V_total")
    y_exprs.append(sum((v for s in scopes for v in s.blood_volume), ca.SX(0)))
    units["V_total"] = "ml"
    input_names, input_starts = _input_names(netlist, open_inputs)
    taken = set(y_names) | {v.name for v in states} | set(specs) | set(input_names)
    for alias, target in netlist.aliases.items():
        if target not in specs:
            raise InputError(netlist.source, f"aliases.{alias}", f"no parameter {target!r}")
        if alias in taken:
            raise InputError(netlist.source, f"aliases.{alias}", "the name is already a "
                             "variable of the model")
    units.update({name: spec.unit for name, spec in specs.items()})
    units.update({name: var.unit for name, var in zip(input_names, open_inputs, strict=True)})
    return Dae(
        t=time, x=x, z=z, u=u, p=p, m=m,
        ode=resolve(ca.vertcat(*[d for s in scopes for d in s.derivatives])),
        alg=resolve(ca.vertcat(*torn.residuals)),
        guard=resolve(ca.vertcat(*[g for s in scopes for g in s.guards])),
        y=resolve(ca.vertcat(*y_exprs)),
        x0=_start_state(scopes, x, blood_volume) if distributes else
        ca.vertcat(*[v.start for v in states]),
        z0=ca.DM([algebraics[j].start for j in torn.kept]),
        x_names=tuple(v.name for v in states),
        z_names=tuple(algebraics[j].name for j in torn.kept),
        u_names=input_names,
        u_start=input_starts,
        p_names=tuple(specs),
        m_names=tuple(v.name for v in modes),
        y_names=tuple(y_names),
        units=units,
        parameter_specs=specs,
        aliases=dict(netlist.aliases),
    )
