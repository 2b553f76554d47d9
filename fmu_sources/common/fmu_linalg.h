/*
 * fmu_linalg.h -- small dense linear algebra for the fourd-cosim models (C99, no malloc, no global
 * state, re-entrant: safe for several FMU instances stepping on different threads).
 *
 * Storage: row-major and contiguous. Element (i, j) of an r x c matrix A is A[i*c + j]; a vector is
 * a plain array. Every dimension is limited to FLA_MAX (work arrays live on the stack: the largest
 * routine, fla_expm, uses about 9 * FLA_MAX^2 doubles = 72 KiB for FLA_MAX = 32).
 * Unless a function says otherwise, outputs must not alias inputs.
 *
 * Functions that can fail return a FlaStatus (FLA_OK = 0); fla_status_str() gives a message.
 *
 * References:
 *  - LU with partial pivoting: Golub & Van Loan, "Matrix Computations", 4th ed., alg. 3.4.1.
 *  - SVD by one-sided (Hestenes) Jacobi rotations: Golub & Van Loan sec. 8.6.3; Demmel & Veselic,
 *    SIAM J. Matrix Anal. Appl. 13(4), 1992 (high relative accuracy).
 *  - Pseudo-inverse A+ = V diag(1/s_i) U^T over s_i > rtol * s_max (as numpy.linalg.pinv).
 *  - Matrix exponential: Higham, "The scaling and squaring method for the matrix exponential
 *    revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005, alg. 2.3 (Pade degrees 3/5/7/9/13, the
 *    algorithm behind scipy.linalg.expm, here without balancing).
 *  - Zero-order-hold discretisation: Van Loan, IEEE TAC 23(3), 1978: expm([A B; 0 0] h) =
 *    [Ad Bd; 0 I] (as scipy.signal.cont2discrete(..., method="zoh")).
 */
#ifndef FMU_LINALG_H
#define FMU_LINALG_H

#ifndef FLA_MAX
#define FLA_MAX 32 /* largest row/column count any routine accepts */
#endif

typedef enum {
    FLA_OK = 0,
    FLA_E_SIZE = 1, /* a dimension is < 1 or > FLA_MAX (or n + m > FLA_MAX for the ZOH) */
    FLA_E_SINGULAR = 2, /* LU met an exactly zero pivot */
    FLA_E_NOCONV = 3, /* Jacobi SVD did not converge in its sweep limit */
    FLA_E_NONFINITE = 4 /* an input holds NaN or Inf */
} FlaStatus;

/* A static message for a status code ("ok", "matrix dimension out of range", ...). */
const char *fla_status_str(int status);

/* ---- elementwise and products (always succeed; dimensions are the caller's responsibility) ---- */
void fla_zero(int r, int c, double *A);
void fla_identity(int n, double *A);
void fla_copy(int r, int c, const double *A, double *B); /* B = A (may alias)        */
void fla_transpose(int r, int c, const double *A, double *At); /* At (c x r) = A^T          */
void fla_scale(int r, int c, double s, double *A); /* A *= s                    */
void fla_axpy(int r, int c, double a, const double *X, double *Y); /* Y += a X                  */
void fla_matvec(int r, int c, const double *A, const double *x, double *y); /* y = A x   */
void fla_matmul(int r, int k, int c, const double *A, const double *B, double *C); /* C = A B   */
double fla_norm1(int r, int c, const double *A); /* max absolute column sum                      */
double fla_norm_fro(int r, int c, const double *A); /* Frobenius norm                               */
int fla_all_finite(int r, int c, const double *A); /* 1 when no element is NaN or Inf              */

/* ---- LU factorisation with partial pivoting: P A = L U ---------------------------------------- */

/* In place: on return A holds L (unit diagonal, below) and U (on and above the diagonal);
 * piv[i] is the row swapped with row i at step i. FLA_E_SINGULAR on an exactly zero pivot. */
int fla_lu(int n, double *A, int *piv);

/* Solve A X = B with the factors from fla_lu; B (n x nrhs) is overwritten by X. */
void fla_lu_solve(int n, const double *LU, const int *piv, int nrhs, double *B);

/* Solve A X = B (A n x n is not modified; B n x nrhs is overwritten by X). */
int fla_solve(int n, const double *A, int nrhs, double *B);

/* Ainv = A^-1 (n x n). */
int fla_inv(int n, const double *A, double *Ainv);

/* ---- singular values and the pseudo-inverse ---------------------------------------------------- */

/* Thin SVD A = U diag(s) V^T for A r x c, k = min(r, c): U is r x k, s has k entries in
 * descending order, V is c x k. U or V may be NULL when not wanted. */
int fla_svd(int r, int c, const double *A, double *U, double *s, double *V);

/* Moore-Penrose pseudo-inverse Apinv (c x r) of A (r x c). Singular values at or below
 * rtol * s_max are treated as zero; rtol < 0 selects max(r, c) * DBL_EPSILON (numpy >= 2 default).
 * If rank is not NULL it receives the numerical rank. */
int fla_pinv(int r, int c, const double *A, double rtol, double *Apinv, int *rank);

/* ---- matrix exponential and zero-order-hold discretisation ------------------------------------ */

/* E = exp(A) for A n x n (Higham 2005 scaling and squaring). */
int fla_expm(int n, const double *A, double *E);

/* Exact zero-order-hold discretisation of x' = A x + B u over a step h: x[k+1] = Ad x[k] + Bd u[k]
 * with u held constant over the step. A n x n, B n x m, Ad n x n, Bd n x m; needs n + m <= FLA_MAX.
 * Stack: fla_expm's work arrays plus 2 * FLA_MAX^2 doubles (88 KiB in all for FLA_MAX = 32). */
int fla_c2d_zoh(int n, int m, const double *A, const double *B, double h, double *Ad, double *Bd);

#endif
