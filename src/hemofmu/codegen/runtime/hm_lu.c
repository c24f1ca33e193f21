/* hemofmu runtime: LU with partial pivoting, column-major, skipping the zeros of sparse
 * matrices: the algebraic equations' Jacobian, and the stage Jacobian when the static
 * order of hm_stage_lu.c has too small a pivot. */
#include <math.h>

#include "hm_solver_internal.h"

static void record_pattern(int n, const double *a, lu_pattern pat) {
    int nl = 0, nu = 0;
    for (int k = 0; k < n; k++) {
        pat.l_start[k] = nl;
        pat.u_start[k] = nu;
        for (int i = k + 1; i < n; i++)
            if (a[i + k * n] != 0.0) { pat.l_val[nl] = a[i + k * n]; pat.l_row[nl++] = i; }
        for (int i = 0; i < k; i++)
            if (a[i + k * n] != 0.0) { pat.u_val[nu] = a[i + k * n]; pat.u_row[nu++] = i; }
        pat.inv_diag[k] = 1.0 / a[k + k * n];
    }
    pat.l_start[n] = nl;
    pat.u_start[n] = nu;
}

int hm_lu_factor(int n, double *a, int *piv, lu_pattern pat) {
    int *rows = pat.l_row;  /* scratch for the current column's nonzero rows */
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(a[k + k * n]);
        for (int i = k + 1; i < n; i++)
            if (fabs(a[i + k * n]) > best) { best = fabs(a[i + k * n]); p = i; }
        piv[k] = p;
        if (best == 0.0 || !isfinite(best)) return HM_FAIL;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double tmp = a[k + j * n]; a[k + j * n] = a[p + j * n]; a[p + j * n] = tmp;
            }
        double inv = 1.0 / a[k + k * n];
        int count = 0;
        for (int i = k + 1; i < n; i++)
            if (a[i + k * n] != 0.0) { a[i + k * n] *= inv; rows[count++] = i; }
        for (int j = k + 1; j < n; j++) {
            double f = a[k + j * n];
            if (f != 0.0)
                for (int q = 0; q < count; q++) a[rows[q] + j * n] -= a[rows[q] + k * n] * f;
        }
    }
    record_pattern(n, a, pat);
    return HM_OK;
}

void hm_lu_solve(int n, const int *piv, lu_pattern pat, double *b) {
    for (int k = 0; k < n; k++)  /* rows were swapped whole: permute b first (LAPACK getrs) */
        if (piv[k] != k) { double tmp = b[k]; b[k] = b[piv[k]]; b[piv[k]] = tmp; }
    for (int k = 0; k < n; k++) {
        double bk = b[k];
        if (bk != 0.0)
            for (int q = pat.l_start[k]; q < pat.l_start[k + 1]; q++)
                b[pat.l_row[q]] -= pat.l_val[q] * bk;
    }
    for (int k = n - 1; k >= 0; k--) {
        b[k] *= pat.inv_diag[k];
        double bk = b[k];
        if (bk != 0.0)
            for (int q = pat.u_start[k]; q < pat.u_start[k + 1]; q++)
                b[pat.u_row[q]] -= pat.u_val[q] * bk;
    }
}
