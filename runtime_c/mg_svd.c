/* mg_svd.c - see mg_svd.h */
#include <math.h>
#include <string.h>
#include "mg_linalg.h"
#include "mg_svd.h"

int mg_svd(int n, const double *A, double *U, double *s, double *V, double *work) {
    double *W = work, scale = 0;
    int i, j, k, sweep;
    if (n <= 0 || !A || !U || !s || !V || !work) return MG_E_ARG;
    if (!mg_all_finite(A, n * n)) return MG_E_NONFINITE;
    memcpy(W, A, sizeof(double) * n * n);
    for (i = 0; i < n * n; ++i) { V[i] = 0; scale = fmax(scale, fabs(A[i])); }
    for (i = 0; i < n; ++i) V[i + n * i] = 1;
    for (sweep = 0; sweep < 60; ++sweep) { /* rotate column pairs until orthogonal */
        int rotated = 0;
        for (j = 0; j < n - 1; ++j)
            for (k = j + 1; k < n; ++k) {
                double a = 0, b = 0, c = 0, zeta, t, cs, sn;
                for (i = 0; i < n; ++i) {
                    a += W[i + n * j] * W[i + n * j];
                    b += W[i + n * k] * W[i + n * k];
                    c += W[i + n * j] * W[i + n * k];
                }
                if (fabs(c) <= 1e-15 * sqrt(a * b) || c == 0) continue;
                rotated = 1;
                zeta = (b - a) / (2 * c);
                t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1 + zeta * zeta));
                cs = 1 / sqrt(1 + t * t); sn = cs * t;
                for (i = 0; i < n; ++i) {
                    double x = W[i + n * j], y = W[i + n * k];
                    W[i + n * j] = cs * x - sn * y; W[i + n * k] = sn * x + cs * y;
                    x = V[i + n * j]; y = V[i + n * k];
                    V[i + n * j] = cs * x - sn * y; V[i + n * k] = sn * x + cs * y;
                }
            }
        if (!rotated) break;
    }
    for (j = 0; j < n; ++j) {
        double nrm = 0;
        for (i = 0; i < n; ++i) nrm += W[i + n * j] * W[i + n * j];
        s[j] = sqrt(nrm);
    }
    for (j = 0; j < n; ++j) { /* sort descending, columns of W and V along */
        int best = j;
        for (k = j + 1; k < n; ++k) if (s[k] > s[best]) best = k;
        if (best != j) {
            double t = s[j]; s[j] = s[best]; s[best] = t;
            for (i = 0; i < n; ++i) {
                t = W[i + n * j]; W[i + n * j] = W[i + n * best]; W[i + n * best] = t;
                t = V[i + n * j]; V[i + n * j] = V[i + n * best]; V[i + n * best] = t;
            }
        }
    }
    for (j = 0; j < n; ++j) { /* U = W diag(1/s); null directions completed by Gram-Schmidt */
        if (s[j] > 1e-300 && s[j] > 1e-15 * scale * n) {
            for (i = 0; i < n; ++i) U[i + n * j] = W[i + n * j] / s[j];
        } else {
            int e;
            for (e = 0; e < n; ++e) {
                double nrm = 0;
                for (i = 0; i < n; ++i) U[i + n * j] = i == e;
                for (k = 0; k < j; ++k) {
                    double d = U[e + n * k];
                    for (i = 0; i < n; ++i) U[i + n * j] -= d * U[i + n * k];
                }
                for (i = 0; i < n; ++i) nrm += U[i + n * j] * U[i + n * j];
                if (nrm > 0.25) {
                    nrm = sqrt(nrm);
                    for (i = 0; i < n; ++i) U[i + n * j] /= nrm;
                    break;
                }
            }
        }
    }
    return MG_OK;
}

int mg_clamped_inverse(int n, const double *A, double s_min, double *Ainv, int *clamped,
                       double *work) {
    double *U = work, *V = work + n * n, *s = work + 2 * n * n, *w = work + 2 * n * n + n;
    int i, j, k, st, c = 0;
    if (!(s_min > 0) || !mg_all_finite(&s_min, 1)) return MG_E_ARG;
    if ((st = mg_svd(n, A, U, s, V, w))) return st;
    for (k = 0; k < n; ++k) if (s[k] < s_min) { s[k] = s_min; ++c; }
    for (j = 0; j < n; ++j)
        for (i = 0; i < n; ++i) {
            double acc = 0;
            for (k = 0; k < n; ++k) acc += V[i + n * k] * U[j + n * k] / s[k];
            Ainv[i + n * j] = acc;
        }
    if (clamped) *clamped = c;
    return MG_OK;
}
