"""C code of the static sparse LU (codegen/stage_lu.py): hm_stage_lu.h and hm_stage_lu.c.

The factorisation and the solve are straight-line code over the fixed structure of the
factors, every index a constant (no index arrays, no loops, no zero tests): the solve is
the runtime's most frequent operation (each Newton iteration, each error estimate), and
with index lists it took about 12 instructions per nonzero of the factors.

    int hm_slu_factor(a, l, u, dinv)  factors of the matrix with CasADi nonzeros a: 0, or
                                       1 + the column whose diagonal pivot was rejected
    void hm_slu_solve(l, u, dinv, b)   b := (L U)^-1 b, b in the static row order

A pivot is rejected when it is zero, not finite, or, in the row-equilibrated matrix (each
row scaled by its largest magnitude), below PIVOT_THRESHOLD times the largest entry under it
in its column: threshold pivoting with diagonal preference, at UMFPACK's default tolerance
for its symmetric strategy (UMFPACK_SYM_PIVOT_TOLERANCE = 0.001; Davis 2004, ACM TOMS 30(2)
196). The runtime then factorises with partial pivoting. The factors are only the iteration
matrix of a simplified Newton, whose converged stages do not depend on them. Measured over a
minute of `normal` and of `lvad`, fixed and error-controlled steps: 0 of 2500-6000
factorisations rejected; at 0.1, UMFPACK's tolerance for off-diagonal pivots, 14-44 % of
them were, in the minimum-degree order (2-9 in the interleaved one).
"""

from __future__ import annotations

from hemofmu.codegen.render import c_array
from hemofmu.codegen.stage_lu import StageLu

PIVOT_THRESHOLD = 0.001


def _slot(lu: StageLu, row: int, column: int) -> str:
    """The C lvalue that holds entry (row, column) of the factors during factorisation."""
    if row == column:
        return f"dinv[{column}]"
    if row < column:
        start, rows, name = lu.u_start[column], lu.u_row, "u"
    else:
        start, rows, name = lu.l_start[column], lu.l_row, "l"
    end = (lu.u_start if name == "u" else lu.l_start)[column + 1]
    return f"{name}[{start + rows[start:end].index(row)}]"


def _column_code(lu: StageLu, k: int) -> list[str]:
    """Left-looking elimination of column k, its pivot test and scaling."""
    upper = lu.u_row[lu.u_start[k]:lu.u_start[k + 1]]
    lower = lu.l_row[lu.l_start[k]:lu.l_start[k + 1]]
    given = {lu.a_row[q]: lu.a_source[q] for q in range(lu.a_start[k], lu.a_start[k + 1])}
    code = [f"    /* column {k} */"]
    code += [f"    {_slot(lu, i, k)} = {f'a[{given[i]}]' if i in given else '0.0'};"
             for i in [*upper, k, *lower]]
    for q, j in enumerate(upper, start=lu.u_start[k]):
        code += [f"    {_slot(lu, i, k)} -= l[{p}] * u[{q}];"
                 for p, i in enumerate(lu.l_row[lu.l_start[j]:lu.l_start[j + 1]],
                                       start=lu.l_start[j])]
    code.append("    big = 0.0;")
    code += [f"    LARGER(big, fabs(l[{p}]) * s[{i}]);"
             for p, i in enumerate(lower, start=lu.l_start[k])]
    code.append(f"    if (REJECTED(dinv[{k}], s[{k}], big)) return {k + 1};")
    code.append(f"    dinv[{k}] = 1.0 / dinv[{k}];")
    code += [f"    l[{p}] *= dinv[{k}];" for p in range(lu.l_start[k], lu.l_start[k + 1])]
    return code


def factor_code(lu: StageLu) -> list[str]:
    """hm_slu_factor."""
    code = ["int hm_slu_factor(const double *a, double *l, double *u, double *dinv) {",
            f"    double s[{lu.size}] = {{0.0}}, big;  /* s: 1 / the largest magnitude per row */"]
    code += [f"    LARGER(s[{lu.a_row[q]}], fabs(a[{lu.a_source[q]}]));"
             for q in range(len(lu.a_row))]
    code.append(f"    for (int i = 0; i < {lu.size}; i++) s[i] = 1.0 / s[i];")
    for k in range(lu.size):
        code += _column_code(lu, k)
    return [*code, "    return 0;", "}"]


def solve_code(lu: StageLu) -> list[str]:
    """hm_slu_solve: forward substitution with L (unit diagonal), backward with U."""
    code = ["void hm_slu_solve(const double *l, const double *u, const double *dinv, double *b) {"]
    for k in range(lu.size):
        code += [f"    b[{i}] -= l[{p}] * b[{k}];"
                 for p, i in enumerate(lu.l_row[lu.l_start[k]:lu.l_start[k + 1]],
                                       start=lu.l_start[k])]
    for k in reversed(range(lu.size)):
        code.append(f"    b[{k}] *= dinv[{k}];")
        code += [f"    b[{j}] -= u[{q}] * b[{k}];"
                 for q, j in enumerate(lu.u_row[lu.u_start[k]:lu.u_start[k + 1]],
                                       start=lu.u_start[k])]
    return [*code, "}"]


def stage_lu_header(lu: StageLu) -> str:
    """hm_stage_lu.h: sizes, the factorised order of equations (gather) and unknowns
    (scatter), CasADi's nonzeros by column (for the runtime's partial-pivoting fallback),
    and the two functions."""
    arrays = {"GATHER": lu.gather, "SCATTER": lu.scatter, "A_START": lu.a_start,
              "A_SOURCE": lu.a_source, "A_ROW": lu.a_row}
    lines = ["/* generated by hemofmu (codegen/stage_lu_c.py): the static LU of the stage "
             "Jacobian */", "#ifndef HM_STAGE_LU_H", "#define HM_STAGE_LU_H",
             f"#define HM_SLU_NNZ_A {len(lu.a_row)}", f"#define HM_SLU_NNZ_L {len(lu.l_row)}",
             f"#define HM_SLU_NNZ_U {len(lu.u_row)}"]
    lines += [c_array("int", f"HM_SLU_{name}", [str(v) for v in values])
              for name, values in arrays.items()]
    lines += ["int hm_slu_factor(const double *a, double *l, double *u, double *dinv);",
              "void hm_slu_solve(const double *l, const double *u, const double *dinv, "
              "double *b);", "#endif", ""]
    return "\n".join(lines)


def stage_lu_source(lu: StageLu) -> str:
    """hm_stage_lu.c: hm_slu_factor and hm_slu_solve."""
    lines = ["/* generated by hemofmu (codegen/stage_lu_c.py): do not edit */",
             "#include <math.h>", "",
             "#define LARGER(m, v) do { double v_ = (v); if (!(v_ <= (m))) (m) = v_; } while (0)",
             "#define REJECTED(p, s, big) (!(fabs(p) * (s) >= "
             f"{PIVOT_THRESHOLD!r} * (big)) || (p) == 0.0 || !isfinite(p))", ""]
    return "\n".join([*lines, *factor_code(lu), "", *solve_code(lu), ""])
