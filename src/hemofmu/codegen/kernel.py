"""The CasADi functions that make up the generated C kernel of an FMU.

All are SX functions of the flat Dae, so the generated C is plain straight-line code with
no solver machinery; the hand-written runtime (runtime/*.c) does Newton, LU, the Radau
IIA step and event location on top of them.

    hm_start(p)                       -> x0, z0, d0
    hm_constraint(p)                  -> parameter constraints, each required > 0
    hm_dae(t, x, z, u, p, m)          -> ode, alg
    hm_alg(t, x, z, u, p, m)          -> alg, d alg / d z (dense)
    hm_guard(t, x, z, u, p, m)        -> g
    hm_output(t, x, z, u, p, m, d)    -> y
    hm_latch(t, x, z, u, p, m, d, m_prev) -> d after an event from modes m_prev to m
    hm_stage(w, t0, h, x0, u, p, m)   -> R: the 2-stage Radau IIA equations in w
    hm_stage_jac(same)                -> dR/dw (sparse: its structural nonzeros, by column)
    hm_sens(t, x, z, u, p, m, d)      -> d[y; ode]/d[x; u] with z eliminated (dense)

and, for FMI 3.0 only (derivative_functions), the two products with that total derivative J
that fmi3GetDirectionalDerivative and fmi3GetAdjointDerivative return, each its own
function in CasADi's forward or reverse mode (no dense J is formed):

    hm_fwd(t, x, z, u, p, m, d, seed)  -> J seed      (seed over [x; u])
    hm_adj(t, x, z, u, p, m, d, seed)  -> J^T seed    (seed over [y; ode])
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from hemofmu.model.dae import Dae

# Radau IIA, 2 stages, order 3, stiffly accurate (the last stage is the step's end).
RADAU_C = (1.0 / 3.0, 1.0)
RADAU_A = ((5.0 / 12.0, -1.0 / 12.0), (3.0 / 4.0, 1.0 / 4.0))


def stage_functions(dae: Dae) -> tuple[ca.Function, ca.Function]:
    """hm_stage, hm_stage_jac: residual and Jacobian of the Radau IIA stage equations.

    The unknowns are w = [X1 Z1 X2 Z2], the states and algebraics at the two stages.
    """
    nx, nz = dae.x.numel(), dae.z.numel()
    w = ca.SX.sym("w", len(RADAU_C) * (nx + nz))
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    x0 = ca.SX.sym("x0", nx)
    stages = [(w[k * (nx + nz): k * (nx + nz) + nx], w[k * (nx + nz) + nx: (k + 1) * (nx + nz)])
              for k in range(len(RADAU_C))]
    slopes, constraints = [], []
    for c, (xk, zk) in zip(RADAU_C, stages, strict=True):
        ode, alg = dae.f_dae(t0 + c * h, xk, zk, dae.u, dae.p, dae.m)
        slopes.append(ode)
        constraints.append(alg)
    residual = []
    for row, (xk, _), alg in zip(RADAU_A, stages, constraints, strict=True):
        residual += [xk - x0 - h * sum(a * f for a, f in zip(row, slopes, strict=True)), alg]
    r = ca.vertcat(*residual)
    names = ["w", "t0", "h", "x0", "u", "p", "m"]
    inputs = [w, t0, h, x0, dae.u, dae.p, dae.m]
    return (ca.Function("hm_stage", inputs, [r], names, ["r"]),
            ca.Function("hm_stage_jac", inputs, [ca.jacobian(r, w)], names, ["J"]))


def sensitivity_function(dae: Dae) -> ca.Function:
    """hm_sens: total derivative of outputs and state derivatives w.r.t. states and inputs.

    The algebraics are eliminated by the implicit function theorem,
    dz/dv = -(d alg/dz)^-1 d alg/dv, with the (small) linear solve done symbolically.
    """
    known = ca.vertcat(dae.x, dae.u)
    unknown = ca.vertcat(dae.y, dae.ode)
    direct = ca.jacobian(unknown, known)
    if dae.z.numel():
        dz = -ca.solve(ca.jacobian(dae.alg, dae.z), ca.jacobian(dae.alg, known))
        direct = direct + ca.jacobian(unknown, dae.z) @ dz
    return dae.function_with_latches("hm_sens", [ca.densify(direct)], ["J"])


def derivative_functions(dae: Dae) -> list[ca.Function]:
    """hm_fwd and hm_adj: J seed and J^T seed for J = d[y; ode]/d[x; u] with the algebraics
    eliminated (as hm_sens), in forward mode (ca.jtimes) and in reverse mode (ca.jtimes
    transposed), the implicit function theorem applied to the seed: forward
    dz = -A^-1 (d alg/dv) seed, reverse lambda = A^-T (d [y; ode]/dz)^T seed, A = d alg/dz."""
    known = ca.vertcat(dae.x, dae.u)
    unknown = ca.vertcat(dae.y, dae.ode)
    forward_seed = ca.SX.sym("seed", known.numel())
    reverse_seed = ca.SX.sym("seed", unknown.numel())
    forward = ca.jtimes(unknown, known, forward_seed)
    reverse = ca.jtimes(unknown, known, reverse_seed, True)
    if dae.z.numel():
        a = ca.jacobian(dae.alg, dae.z)
        dz = -ca.solve(a, ca.jtimes(dae.alg, known, forward_seed))
        forward = forward + ca.jtimes(unknown, dae.z, dz)
        lam = ca.solve(a.T, ca.jtimes(unknown, dae.z, reverse_seed, True))
        reverse = reverse - ca.jtimes(dae.alg, known, lam, True)
    names = ["t", "x", "z", "u", "p", "m", "d", "seed"]
    inputs = [*dae.inputs, dae.d]
    return [ca.Function("hm_fwd", [*inputs, forward_seed], [forward], names, ["sens"]),
            ca.Function("hm_adj", [*inputs, reverse_seed], [reverse], names, ["sens"])]


def kernel_functions(dae: Dae, fmi_version: int = 2) -> list[ca.Function]:
    """Every function the runtime of an FMI `fmi_version` FMU calls, named as the C symbols
    it expects."""
    extra = derivative_functions(dae) if fmi_version == 3 else []
    return [
        ca.Function("hm_start", [dae.p], [dae.x0, ca.SX(dae.z0), ca.SX(ca.DM(dae.d_start))],
                    ["p"], ["x0", "z0", "d0"]),
        ca.Function("hm_constraint", [dae.p], [dae.constraint], ["p"], ["g"]),
        dae.function("hm_dae", [dae.ode, dae.alg], ["ode", "alg"]),
        dae.function("hm_alg", [dae.alg, ca.densify(ca.jacobian(dae.alg, dae.z))],
                     ["alg", "J"]),
        dae.function("hm_guard", [dae.guard], ["g"]),
        dae.function_with_latches("hm_output", [dae.y], ["y"]),
        dae.latch_function("hm_latch"),
        *stage_functions(dae),
        sensitivity_function(dae),
        *extra,
    ]


# Functions generated into a C file of their own, compiled side by side with hm_kernel.c:
# hm_sens, only for fmi2GetDirectionalDerivative, took 1.9 s of `normal`'s 3.4 s of -O2
# compilation of the CasADi functions, each compiled alone (3.2 s of 5.6 s for `bivad`).
SEPARATE_FILES = {"hm_sens": "hm_kernel_sens", "hm_fwd": "hm_kernel_adj",
                  "hm_adj": "hm_kernel_adj"}


# Functions the runtime calls through one argument layout (model_args and stage_args in
# runtime/hm_solver_internal.h): each one's inputs are the first inputs of its layout's
# longest member, whose names give the layout's slots (HM_ARG_MODEL_T, HM_ARG_STAGES_W).
CALL_LAYOUTS = {"model": ("hm_dae", "hm_alg", "hm_guard", "hm_output", "hm_latch", "hm_sens"),
                "stages": ("hm_stage", "hm_stage_jac")}


def _slot(kind: str, owner: str, slot: str, index: int) -> str:
    return f"#define HM_{kind}_{owner.removeprefix('hm_').upper()}_{slot.upper()} {index}"


def slot_header(functions: list[ca.Function]) -> str:
    """hm_kernel_slots.h: the argument and result slot of every input and output of every
    kernel function by name (HM_ARG_LATCH_M_PREV, HM_RES_DAE_ALG), and of each
    CALL_LAYOUTS layout (HM_ARG_MODEL_T), so that the runtime fills no slot by position."""
    by_name = {f.name(): f for f in functions}
    lines = ["/* generated by hemofmu from the kernel functions: do not edit */",
             "#ifndef HM_KERNEL_SLOTS_H", "#define HM_KERNEL_SLOTS_H"]
    for f in functions:
        lines += [_slot("ARG", f.name(), n, k) for k, n in enumerate(f.name_in())]
        lines += [_slot("RES", f.name(), n, k) for k, n in enumerate(f.name_out())]
    for layout, members in CALL_LAYOUTS.items():
        inputs = [by_name[m].name_in() for m in members]
        longest = max(inputs, key=len)
        for member, names in zip(members, inputs, strict=True):
            if names != longest[:len(names)]:
                raise ValueError(f"kernel function {member}: inputs {names} do not start as "
                                 f"the {layout} layout {longest}")
        lines += [_slot("ARG", layout, n, k) for k, n in enumerate(longest)]
    return "\n".join([*lines, "#endif", ""])


def generate_kernel(functions: list[ca.Function], folder: str) -> list[str]:
    """Write the kernel functions as C with headers into `folder`: hm_kernel.c and one file
    per SEPARATE_FILES stem, and their slots (hm_kernel_slots.h); returns the C file
    names."""
    files: dict[str, list[ca.Function]] = {}
    for function in functions:
        files.setdefault(SEPARATE_FILES.get(function.name(), "hm_kernel"), []).append(function)
    for stem, members in files.items():
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": True, "casadi_real": "double",
                                                   "casadi_int": "long long int"})
        for function in members:
            generator.add(function)
        generator.generate(folder + "/")
    Path(folder, "hm_kernel_slots.h").write_text(slot_header(functions))
    return sorted(f"{stem}.c" for stem in files)
