/* mg_linalg.c - see mg_linalg.h */
#include <math.h>
#include "mg_linalg.h"
#include "mg_status.h"

const char *mg_status_str(int status) {
    switch (status) {
    case MG_OK: return "ok";
    case MG_E_ARG: return "bad argument";
    case MG_E_NONFINITE: return "non-finite input";
    case MG_E_SINGULAR: return "singular matrix";
    case MG_E_UNREACHABLE: return "target unreachable";
    case MG_E_DIVERGED: return "state diverged";
    case MG_E_MODEL: return "model function failed";
    case MG_E_WORKSPACE: return "workspace too small";
    default: return "unknown status";
    }
}

int mg_all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!(x[i] - x[i] == 0.0)) return 0; /* false for NaN and +-inf */
    return 1;
}

int mg_lu(int n, double *A, mg_int *piv) {
    int i, j, k;
    double amax = 0.0;
    for (i = 0; i < n * n; ++i) {
        double a = fabs(A[i]);
        if (!(a <= 1e300)) return MG_E_SINGULAR;
        if (a > amax) amax = a;
    }
    if (amax == 0.0) return MG_E_SINGULAR;
    for (k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(A[k + n * k]);
        for (i = k + 1; i < n; ++i)
            if (fabs(A[i + n * k]) > best) { best = fabs(A[i + n * k]); p = i; }
        if (!(best > 1e-14 * amax)) return MG_E_SINGULAR;
        piv[k] = p;
        if (p != k)
            for (j = 0; j < n; ++j) {
                double t = A[k + n * j]; A[k + n * j] = A[p + n * j]; A[p + n * j] = t;
            }
        for (i = k + 1; i < n; ++i) {
            double l = A[i + n * k] / A[k + n * k];
            A[i + n * k] = l;
            for (j = k + 1; j < n; ++j) A[i + n * j] -= l * A[k + n * j];
        }
    }
    return MG_OK;
}

void mg_lu_solve(int n, const double *LU, const mg_int *piv, double *b) {
    int i, j;
    for (i = 0; i < n; ++i) {
        int p = (int)piv[i];
        if (p != i) { double t = b[i]; b[i] = b[p]; b[p] = t; }
    }
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j) b[i] -= LU[i + n * j] * b[j];
    for (i = n - 1; i >= 0; --i) {
        for (j = i + 1; j < n; ++j) b[i] -= LU[i + n * j] * b[j];
        b[i] /= LU[i + n * i];
    }
}

int mg_chol(int n, double *A) {
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double d = A[j + n * j];
        for (k = 0; k < j; ++k) d -= A[j + n * k] * A[j + n * k];
        if (!(d > 0.0) || !(d < 1e300)) return MG_E_SINGULAR;
        d = sqrt(d);
        A[j + n * j] = d;
        for (i = j + 1; i < n; ++i) {
            double v = A[i + n * j];
            for (k = 0; k < j; ++k) v -= A[i + n * k] * A[j + n * k];
            A[i + n * j] = v / d;
        }
    }
    return MG_OK;
}

void mg_chol_solve(int n, const double *L, double *b) {
    int i, j;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < i; ++j) b[i] -= L[i + n * j] * b[j];
        b[i] /= L[i + n * i];
    }
    for (i = n - 1; i >= 0; --i) {
        for (j = i + 1; j < n; ++j) b[i] -= L[j + n * i] * b[j];
        b[i] /= L[i + n * i];
    }
}

int mg_sym_eig(int n, double *A, double *w, double *V) {
    int i, j, k, sweep;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    for (i = 0; i < n * n; ++i) V[i] = 0.0;
    for (i = 0; i < n; ++i) V[i + n * i] = 1.0;
    for (sweep = 0; sweep < 100; ++sweep) {
        double off = 0.0, tot = 0.0;
        for (j = 0; j < n; ++j)
            for (i = 0; i < n; ++i) {
                tot += A[i + n * j] * A[i + n * j];
                if (i != j) off += A[i + n * j] * A[i + n * j];
            }
        if (off <= 1e-30 * tot || off == 0.0) break;
        for (k = 0; k < n - 1; ++k)
            for (j = k + 1; j < n; ++j) {
                double apq = A[k + n * j], app, aqq, theta, t, c, s;
                if (apq == 0.0) continue;
                app = A[k + n * k]; aqq = A[j + n * j];
                theta = (aqq - app) / (2.0 * apq);
                t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(t * t + 1.0); s = t * c;
                for (i = 0; i < n; ++i) { /* A <- A G (columns k, j) */
                    double aik = A[i + n * k], aij = A[i + n * j];
                    A[i + n * k] = c * aik - s * aij;
                    A[i + n * j] = s * aik + c * aij;
                }
                for (i = 0; i < n; ++i) { /* A <- G^T A (rows k, j) */
                    double aki = A[k + n * i], aji = A[j + n * i];
                    A[k + n * i] = c * aki - s * aji;
                    A[j + n * i] = s * aki + c * aji;
                }
                for (i = 0; i < n; ++i) {
                    double vik = V[i + n * k], vij = V[i + n * j];
                    V[i + n * k] = c * vik - s * vij;
                    V[i + n * j] = s * vik + c * vij;
                }
            }
    }
    for (i = 0; i < n; ++i) w[i] = A[i + n * i];
    for (i = 1; i < n; ++i) { /* insertion sort, eigenvectors along */
        for (j = i; j > 0 && w[j - 1] > w[j]; --j) {
            double t = w[j]; w[j] = w[j - 1]; w[j - 1] = t;
            for (k = 0; k < n; ++k) {
                t = V[k + n * j]; V[k + n * j] = V[k + n * (j - 1)]; V[k + n * (j - 1)] = t;
            }
        }
    }
    return MG_OK;
}

void mg_gemm(int m, int n, int k, double alpha, const double *A, const double *B,
             double beta, double *C) {
    int i, j, l;
    for (j = 0; j < n; ++j) {
        for (i = 0; i < m; ++i) C[i + m * j] = beta == 0.0 ? 0.0 : beta * C[i + m * j];
        for (l = 0; l < k; ++l) {
            double b = alpha * B[l + k * j];
            if (b == 0.0) continue;
            for (i = 0; i < m; ++i) C[i + m * j] += A[i + m * l] * b;
        }
    }
}

void mg_gemv(int m, int n, double alpha, const double *A, const double *x, double beta,
             double *y) {
    int i, j;
    for (i = 0; i < m; ++i) y[i] = beta == 0.0 ? 0.0 : beta * y[i];
    for (j = 0; j < n; ++j) {
        double b = alpha * x[j];
        if (b == 0.0) continue;
        for (i = 0; i < m; ++i) y[i] += A[i + m * j] * b;
    }
}
