"""The static sparse LU of the stage Jacobian: its order and the generated C, checked against
numpy on matrices with the stage Jacobian's pattern; and the compilation of a kernel's C."""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hemofmu.codegen.build import BuildError, compile_shared
from hemofmu.codegen.kernel import RADAU_C, kernel_functions
from hemofmu.codegen.stage_lu import StageLu, stage_lu
from hemofmu.codegen.stage_lu_c import stage_lu_header, stage_lu_source
from hemofmu.model import load_model


@pytest.fixture(scope="module")
def pattern() -> ca.Sparsity:
    functions = {f.name(): f for f in kernel_functions(load_model("normal").dae)}
    return functions["hm_stage_jac"].sparsity_out(0)


@pytest.fixture(scope="module")
def lu(pattern: ca.Sparsity) -> StageLu:
    return stage_lu(pattern, len(RADAU_C))


@pytest.fixture(scope="module")
def compiled(lu: StageLu, tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    folder = tmp_path_factory.mktemp("stage_lu")
    (folder / "hm_stage_lu.h").write_text(stage_lu_header(lu))
    (folder / "hm_stage_lu.c").write_text(stage_lu_source(lu))
    library = folder / "stage_lu.so"
    subprocess.run(["gcc", "-O2", "-Wall", "-Werror", "-std=c99", "-shared", "-fPIC",
                    str(folder / "hm_stage_lu.c"), "-o", str(library), "-lm"], check=True)
    return ctypes.CDLL(str(library))


def doubles(values: np.ndarray) -> ctypes.Array:
    return (ctypes.c_double * len(values))(*values)


def factor_and_solve(compiled: ctypes.CDLL, lu: StageLu, values: np.ndarray,
                     rhs: np.ndarray) -> tuple[int, np.ndarray]:
    """hm_slu_factor's status and hm_slu_solve's solution (in the stage order)."""
    l_val, u_val = doubles(np.zeros(len(lu.l_row) or 1)), doubles(np.zeros(len(lu.u_row) or 1))
    diag = doubles(np.zeros(lu.size))
    status = compiled.hm_slu_factor(doubles(values), l_val, u_val, diag)
    b = doubles(rhs[lu.gather])
    compiled.hm_slu_solve(l_val, u_val, diag, b)
    solution = np.empty(lu.size)
    solution[lu.scatter] = np.array(b[:])
    return status, solution


def stage_matrix(pattern: ca.Sparsity, lu: StageLu, factorised: np.ndarray) -> np.ndarray:
    """CasADi's nonzeros of the stage-ordered matrix whose factorised form (rows and columns
    in the factorised order) is `factorised`."""
    matrix = np.zeros((lu.size, lu.size))
    matrix[np.ix_(lu.gather, lu.scatter)] = factorised
    return np.array(ca.project(ca.DM(matrix), pattern).nonzeros())


def test_row_order_has_a_structurally_nonzero_diagonal(pattern: ca.Sparsity, lu: StageLu) -> None:
    dense = np.array(ca.DM(pattern, 1.0).full())
    assert sorted(lu.gather) == sorted(lu.scatter) == list(range(lu.size))
    assert all(dense[r, c] for r, c in zip(lu.gather, lu.scatter, strict=True))
    # each state keeps its own equation; only the algebraic equations (3 per stage) move
    moved = sum(1 for r, c in zip(lu.gather, lu.scatter, strict=True) if r != c)
    assert 0 < moved <= 2 * 3


def test_generated_lu_solves_like_numpy(pattern: ca.Sparsity, lu: StageLu,
                                        compiled: ctypes.CDLL) -> None:
    rng = np.random.default_rng(3)
    # random entries, 10 added to each diagonal pivot
    values = rng.normal(size=pattern.nnz()) + stage_matrix(pattern, lu, 10.0 * np.eye(lu.size))
    matrix = np.array(ca.DM(pattern, values).full())
    rhs = rng.normal(size=lu.size)
    status, solution = factor_and_solve(compiled, lu, values, rhs)
    assert status == 0
    np.testing.assert_allclose(solution, np.linalg.solve(matrix, rhs), rtol=1e-10, atol=1e-12)


def test_a_small_diagonal_pivot_is_rejected(pattern: ca.Sparsity, lu: StageLu,
                                            compiled: ctypes.CDLL) -> None:
    """Identity but for column and row k (ones on the pattern, right of and under the
    diagonal) with a pivot of 1e-9: column k is the first to see it, and rejects it."""
    full = np.array(ca.DM(pattern, 1.0).full())[np.ix_(lu.gather, lu.scatter)] != 0
    k = next(k for k in range(lu.size) if full[k + 1:, k].any() and full[k, k + 1:].any())
    factorised = np.eye(lu.size)
    factorised[k + 1:, k] = full[k + 1:, k]
    factorised[k, k + 1:] = full[k, k + 1:]
    factorised[k, k] = 1e-9
    status, _ = factor_and_solve(compiled, lu, stage_matrix(pattern, lu, factorised),
                                 np.ones(lu.size))
    assert status == k + 1


def test_a_compile_error_names_the_file_and_leaves_no_objects(tmp_path: Path) -> None:
    (tmp_path / "fine.c").write_text("int fine(void) { return 1; }\n")
    (tmp_path / "broken.c").write_text("int broken(void) { return }\n")
    with pytest.raises(BuildError, match=r"broken\.c"):
        compile_shared(tmp_path, tmp_path / "out" / "kernel.so")
    assert not list(tmp_path.glob("*.o")) and not (tmp_path / "out" / "kernel.so").exists()
