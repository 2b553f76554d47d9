/*
 * fmu_linalg.c -- small dense linear algebra; see fmu_linalg.h for the conventions and references.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "fmu_linalg.h"

#define FLA_SQ (FLA_MAX * FLA_MAX)

const char *fla_status_str(int status) {
    switch (status) {
        case FLA_OK: return "ok";
        case FLA_E_SIZE: return "matrix dimension out of range (1..FLA_MAX)";
        case FLA_E_SINGULAR: return "matrix is singular (zero pivot in LU)";
        case FLA_E_NOCONV: return "Jacobi SVD did not converge";
        case FLA_E_NONFINITE: return "matrix holds NaN or Inf";
        default: return "unknown fmu_linalg status";
    }
}

static int fla_dim_ok(int n) { return n >= 1 && n <= FLA_MAX; }

/* ---- elementwise and products -------------------------------------------------------------------- */

void fla_zero(int r, int c, double *A) {
    for (int i = 0; i < r * c; i++) A[i] = 0.0;
}

void fla_identity(int n, double *A) {
    fla_zero(n, n, A);
    for (int i = 0; i < n; i++) A[i * n + i] = 1.0;
}

void fla_copy(int r, int c, const double *A, double *B) {
    if (A != B) memmove(B, A, sizeof(double) * (size_t)(r * c));
}

void fla_transpose(int r, int c, const double *A, double *At) {
    for (int i = 0; i < r; i++)
        for (int j = 0; j < c; j++) At[j * r + i] = A[i * c + j];
}

void fla_scale(int r, int c, double s, double *A) {
    for (int i = 0; i < r * c; i++) A[i] *= s;
}

void fla_axpy(int r, int c, double a, const double *X, double *Y) {
    for (int i = 0; i < r * c; i++) Y[i] += a * X[i];
}

void fla_matvec(int r, int c, const double *A, const double *x, double *y) {
    for (int i = 0; i < r; i++) {
        double acc = 0.0;
        for (int j = 0; j < c; j++) acc += A[i * c + j] * x[j];
        y[i] = acc;
    }
}

void fla_matmul(int r, int k, int c, const double *A, const double *B, double *C) {
    for (int i = 0; i < r; i++) {
        for (int j = 0; j < c; j++) C[i * c + j] = 0.0;
        for (int l = 0; l < k; l++) {
            const double a = A[i * k + l];
            if (a == 0.0) continue;
            for (int j = 0; j < c; j++) C[i * c + j] += a * B[l * c + j];
        }
    }
}

double fla_norm1(int r, int c, const double *A) {
    double best = 0.0;
    for (int j = 0; j < c; j++) {
        double s = 0.0;
        for (int i = 0; i < r; i++) s += fabs(A[i * c + j]);
        if (s > best) best = s;
    }
    return best;
}

double fla_norm_fro(int r, int c, const double *A) {
    double s = 0.0;
    for (int i = 0; i < r * c; i++) s += A[i] * A[i];
    return sqrt(s);
}

int fla_all_finite(int r, int c, const double *A) {
    for (int i = 0; i < r * c; i++)
        if (!isfinite(A[i])) return 0;
    return 1;
}

/* ---- LU ------------------------------------------------------------------------------------------- */

int fla_lu(int n, double *A, int *piv) {
    if (!fla_dim_ok(n)) return FLA_E_SIZE;
    if (!fla_all_finite(n, n, A)) return FLA_E_NONFINITE;
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (int i = k + 1; i < n; i++) {
            if (fabs(A[i * n + k]) > best) {
                best = fabs(A[i * n + k]);
                p = i;
            }
        }
        piv[k] = p;
        if (best == 0.0) return FLA_E_SINGULAR;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = t;
            }
        }
        const double inv = 1.0 / A[k * n + k];
        for (int i = k + 1; i < n; i++) {
            const double l = A[i * n + k] * inv;
            A[i * n + k] = l;
            if (l == 0.0) continue;
            for (int j = k + 1; j < n; j++) A[i * n + j] -= l * A[k * n + j];
        }
    }
    return FLA_OK;
}

void fla_lu_solve(int n, const double *LU, const int *piv, int nrhs, double *B) {
    for (int k = 0; k < n; k++) {
        if (piv[k] != k) {
            for (int j = 0; j < nrhs; j++) {
                double t = B[k * nrhs + j];
                B[k * nrhs + j] = B[piv[k] * nrhs + j];
                B[piv[k] * nrhs + j] = t;
            }
        }
    }
    for (int i = 1; i < n; i++)
        for (int l = 0; l < i; l++) {
            const double f = LU[i * n + l];
            if (f == 0.0) continue;
            for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= f * B[l * nrhs + j];
        }
    for (int i = n - 1; i >= 0; i--) {
        for (int l = i + 1; l < n; l++) {
            const double f = LU[i * n + l];
            if (f == 0.0) continue;
            for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= f * B[l * nrhs + j];
        }
        const double d = 1.0 / LU[i * n + i];
        for (int j = 0; j < nrhs; j++) B[i * nrhs + j] *= d;
    }
}

int fla_solve(int n, const double *A, int nrhs, double *B) {
    double LU[FLA_SQ];
    int piv[FLA_MAX];
    if (!fla_dim_ok(n) || !fla_dim_ok(nrhs)) return FLA_E_SIZE;
    if (!fla_all_finite(n, nrhs, B)) return FLA_E_NONFINITE;
    fla_copy(n, n, A, LU);
    int st = fla_lu(n, LU, piv);
    if (st != FLA_OK) return st;
    fla_lu_solve(n, LU, piv, nrhs, B);
    return FLA_OK;
}

int fla_inv(int n, const double *A, double *Ainv) {
    if (!fla_dim_ok(n)) return FLA_E_SIZE;
    fla_identity(n, Ainv);
    return fla_solve(n, A, n, Ainv);
}

/* ---- SVD (one-sided Jacobi on the columns of a tall matrix) -------------------------------------- */

#define FLA_JACOBI_SWEEPS 80

/* W (r x c, r >= c) is orthogonalised in place; V (c x c) accumulates the rotations. */
static int fla_jacobi_tall(int r, int c, double *W, double *V) {
    fla_identity(c, V);
    for (int sweep = 0; sweep < FLA_JACOBI_SWEEPS; sweep++) {
        int rotated = 0;
        for (int p = 0; p < c - 1; p++) {
            for (int q = p + 1; q < c; q++) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0;
                for (int i = 0; i < r; i++) {
                    const double wp = W[i * c + p], wq = W[i * c + q];
                    alpha += wp * wp;
                    beta += wq * wq;
                    gamma += wp * wq;
                }
                if (gamma == 0.0 || fabs(gamma) <= DBL_EPSILON * sqrt(alpha) * sqrt(beta)) continue;
                rotated = 1;
                const double zeta = (beta - alpha) / (2.0 * gamma);
                const double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + hypot(1.0, zeta));
                const double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                for (int i = 0; i < r; i++) {
                    const double wp = W[i * c + p], wq = W[i * c + q];
                    W[i * c + p] = cs * wp - sn * wq;
                    W[i * c + q] = sn * wp + cs * wq;
                }
                for (int i = 0; i < c; i++) {
                    const double vp = V[i * c + p], vq = V[i * c + q];
                    V[i * c + p] = cs * vp - sn * vq;
                    V[i * c + q] = sn * vp + cs * vq;
                }
            }
        }
        if (!rotated) return FLA_OK;
    }
    return FLA_E_NOCONV;
}

/* Tall case: A (r x c, r >= c) -> U (r x c), s (c), V (c x c), sorted descending. */
static int fla_svd_tall(int r, int c, const double *A, double *U, double *s, double *V) {
    double W[FLA_SQ], Vw[FLA_SQ];
    fla_copy(r, c, A, W);
    int st = fla_jacobi_tall(r, c, W, Vw);
    if (st != FLA_OK) return st;
    for (int j = 0; j < c; j++) {
        double nrm = 0.0;
        for (int i = 0; i < r; i++) nrm += W[i * c + j] * W[i * c + j];
        s[j] = sqrt(nrm);
    }
    /* selection sort, descending, swapping the matching columns of W and Vw */
    for (int j = 0; j < c - 1; j++) {
        int m = j;
        for (int l = j + 1; l < c; l++)
            if (s[l] > s[m]) m = l;
        if (m == j) continue;
        double t = s[j];
        s[j] = s[m];
        s[m] = t;
        for (int i = 0; i < r; i++) {
            t = W[i * c + j];
            W[i * c + j] = W[i * c + m];
            W[i * c + m] = t;
        }
        for (int i = 0; i < c; i++) {
            t = Vw[i * c + j];
            Vw[i * c + j] = Vw[i * c + m];
            Vw[i * c + m] = t;
        }
    }
    if (U) {
        for (int j = 0; j < c; j++) {
            const double inv = s[j] > 0.0 ? 1.0 / s[j] : 0.0;
            for (int i = 0; i < r; i++) U[i * c + j] = W[i * c + j] * inv;
        }
    }
    if (V) fla_copy(c, c, Vw, V);
    return FLA_OK;
}

int fla_svd(int r, int c, const double *A, double *U, double *s, double *V) {
    if (!fla_dim_ok(r) || !fla_dim_ok(c)) return FLA_E_SIZE;
    if (!fla_all_finite(r, c, A)) return FLA_E_NONFINITE;
    if (r >= c) return fla_svd_tall(r, c, A, U, s, V);
    /* wide: A^T = U' S V'^T, so A = V' S U'^T */
    double At[FLA_SQ];
    fla_transpose(r, c, A, At);
    return fla_svd_tall(c, r, At, V, s, U);
}

int fla_pinv(int r, int c, const double *A, double rtol, double *Apinv, int *rank) {
    double U[FLA_SQ], V[FLA_SQ], s[FLA_MAX];
    if (!fla_dim_ok(r) || !fla_dim_ok(c)) return FLA_E_SIZE;
    const int k = r < c ? r : c;
    int st = fla_svd(r, c, A, U, s, V);
    if (st != FLA_OK) return st;
    if (rtol < 0.0) rtol = (double)(r > c ? r : c) * DBL_EPSILON;
    const double cut = rtol * s[0];
    int rk = 0;
    while (rk < k && s[rk] > cut) rk++;
    /* Apinv (c x r) = V[:, :rk] diag(1/s) U[:, :rk]^T; U is r x k, V is c x k */
    for (int i = 0; i < c; i++)
        for (int j = 0; j < r; j++) {
            double acc = 0.0;
            for (int l = 0; l < rk; l++) acc += V[i * k + l] * U[j * k + l] / s[l];
            Apinv[i * r + j] = acc;
        }
    if (rank) *rank = rk;
    return FLA_OK;
}

/* ---- matrix exponential (Higham 2005, alg. 2.3) -------------------------------------------------- */

static const double fla_b3[] = {120.0, 60.0, 12.0, 1.0};
static const double fla_b5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double fla_b7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
static const double fla_b9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                                2162160.0,     110880.0,     3960.0,       90.0,        1.0};
static const double fla_b13[] = {64764752532480000.0,
                                 32382376266240000.0,
                                 7771770303897600.0,
                                 1187353796428800.0,
                                 129060195264000.0,
                                 10559470521600.0,
                                 670442572800.0,
                                 33522128640.0,
                                 1323241920.0,
                                 40840800.0,
                                 960960.0,
                                 16380.0,
                                 182.0,
                                 1.0};
/* theta_m: largest ||A||_1 for which the degree-m Pade approximant is accurate to unit roundoff */
static const double fla_theta[] = {1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                                   2.097847961257068e0, 5.371920351148152e0};

/* E = (V - U)^-1 (V + U), overwriting U and V. */
static int fla_pade_finish(int n, double *U, double *V, double *E) {
    for (int i = 0; i < n * n; i++) {
        const double u = U[i], v = V[i];
        V[i] = v - u; /* denominator q(A) */
        E[i] = v + u; /* numerator p(A) */
    }
    double LU[FLA_SQ];
    int piv[FLA_MAX];
    fla_copy(n, n, V, LU);
    int st = fla_lu(n, LU, piv);
    if (st != FLA_OK) return st;
    fla_lu_solve(n, LU, piv, n, E);
    return FLA_OK;
}

/* Degrees 3..9: U = A sum b_{2k+1} A^{2k}, V = sum b_{2k} A^{2k}. */
static int fla_pade_low(int n, const double *A, const double *b, int m, double *E) {
    double P[FLA_SQ], A2[FLA_SQ], T[FLA_SQ], U[FLA_SQ], V[FLA_SQ];
    fla_matmul(n, n, n, A, A, A2);
    fla_identity(n, P); /* P = A^{2k} */
    fla_zero(n, n, T);
    fla_zero(n, n, V);
    for (int k = 0; 2 * k <= m; k++) {
        if (k > 0) {
            double Q[FLA_SQ];
            fla_matmul(n, n, n, P, A2, Q);
            fla_copy(n, n, Q, P);
        }
        fla_axpy(n, n, b[2 * k], P, V);
        if (2 * k + 1 <= m) fla_axpy(n, n, b[2 * k + 1], P, T);
    }
    fla_matmul(n, n, n, A, T, U);
    return fla_pade_finish(n, U, V, E);
}

static int fla_pade13(int n, const double *A, double *E) {
    const double *b = fla_b13;
    double A2[FLA_SQ], A4[FLA_SQ], A6[FLA_SQ], T[FLA_SQ], U[FLA_SQ], V[FLA_SQ], W[FLA_SQ];
    fla_matmul(n, n, n, A, A, A2);
    fla_matmul(n, n, n, A2, A2, A4);
    fla_matmul(n, n, n, A4, A2, A6);
    /* U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I] */
    for (int i = 0; i < n * n; i++) T[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
    fla_matmul(n, n, n, A6, T, W);
    for (int i = 0; i < n * n; i++) W[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i];
    for (int i = 0; i < n; i++) W[i * n + i] += b[1];
    fla_matmul(n, n, n, A, W, U);
    /* V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
    for (int i = 0; i < n * n; i++) T[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
    fla_matmul(n, n, n, A6, T, V);
    for (int i = 0; i < n * n; i++) V[i] += b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
    for (int i = 0; i < n; i++) V[i * n + i] += b[0];
    return fla_pade_finish(n, U, V, E);
}

int fla_expm(int n, const double *A, double *E) {
    static const double *const low[] = {fla_b3, fla_b5, fla_b7, fla_b9};
    static const int deg[] = {3, 5, 7, 9};
    if (!fla_dim_ok(n)) return FLA_E_SIZE;
    if (!fla_all_finite(n, n, A)) return FLA_E_NONFINITE;
    const double nrm = fla_norm1(n, n, A);
    for (int i = 0; i < 4; i++)
        if (nrm <= fla_theta[i]) return fla_pade_low(n, A, low[i], deg[i], E);
    int s = 0;
    if (nrm > fla_theta[4]) s = (int)ceil(log2(nrm / fla_theta[4]));
    double As[FLA_SQ];
    fla_copy(n, n, A, As);
    fla_scale(n, n, ldexp(1.0, -s), As);
    int st = fla_pade13(n, As, E);
    if (st != FLA_OK) return st;
    for (int k = 0; k < s; k++) {
        fla_matmul(n, n, n, E, E, As);
        fla_copy(n, n, As, E);
    }
    return fla_all_finite(n, n, E) ? FLA_OK : FLA_E_NONFINITE;
}

int fla_c2d_zoh(int n, int m, const double *A, const double *B, double h, double *Ad, double *Bd) {
    if (!fla_dim_ok(n) || m < 0 || n + m > FLA_MAX) return FLA_E_SIZE;
    if (!isfinite(h)) return FLA_E_NONFINITE;
    const int N = n + m;
    double M[FLA_SQ], E[FLA_SQ];
    fla_zero(N, N, M);
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i * N + j] = A[i * n + j] * h;
        for (int j = 0; j < m; j++) M[i * N + n + j] = B[i * m + j] * h;
    }
    int st = fla_expm(N, M, E);
    if (st != FLA_OK) return st;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) Ad[i * n + j] = E[i * N + j];
        for (int j = 0; j < m; j++) Bd[i * m + j] = E[i * N + n + j];
    }
    return FLA_OK;
}
