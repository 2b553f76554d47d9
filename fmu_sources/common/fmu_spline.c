/*
 * fmu_spline.c -- cubic spline with clamped / natural ends (see fmu_spline.h).
 *
 * Unknowns are the knot second derivatives M_i. Interior rows (i = 1..n-2), h_i = t_{i+1} - t_i:
 *     h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1}
 *         = 6 [ (y_{i+1} - y_i)/h_i - (y_i - y_{i-1})/h_{i-1} ]
 * Clamped start (slope d0):   2 h_0 M_0 + h_0 M_1 = 6 [ (y_1 - y_0)/h_0 - d0 ]
 * Clamped end   (slope dn):   h_{n-2} M_{n-2} + 2 h_{n-2} M_{n-1} = 6 [ dn - (y_{n-1} - y_{n-2})/h_{n-2} ]
 * Natural end:                M = 0.
 * Segment coefficients (dt = t - t_i):
 *     c0 = y_i, c1 = (y_{i+1} - y_i)/h_i - h_i (2 M_i + M_{i+1})/6, c2 = M_i/2, c3 = (M_{i+1} - M_i)/(6 h_i).
 */
#include "fmu_spline.h"

#include <math.h>
#include <string.h>

static int fmu_spline_finite(double x) { return isfinite(x) ? 1 : 0; }

int fmu_spline_build(FmuSpline *s, int n, int dim, const double *t, const double *y, FmuSplineEnd start,
                     const double *d_start, FmuSplineEnd end, const double *d_end, int *bad_index) {
    double h[FMU_SPLINE_MAX_KNOTS];
    double sub[FMU_SPLINE_MAX_KNOTS], diag[FMU_SPLINE_MAX_KNOTS], sup[FMU_SPLINE_MAX_KNOTS];
    double rhs[FMU_SPLINE_MAX_KNOTS], m[FMU_SPLINE_MAX_KNOTS];
    double cp[FMU_SPLINE_MAX_KNOTS];
    int i, k;

    s->n = 0;
    s->dim = 0;
    if (bad_index) *bad_index = -1;
    if (n < 2 || n > FMU_SPLINE_MAX_KNOTS || dim < 1 || dim > FMU_SPLINE_DIM) return FMU_SPLINE_E_COUNT;
    for (i = 0; i < n; i++) {
        int ok = fmu_spline_finite(t[i]);
        for (k = 0; k < dim; k++) ok = ok && fmu_spline_finite(y[i * dim + k]);
        if (!ok) {
            if (bad_index) *bad_index = i;
            return FMU_SPLINE_E_NONFINITE;
        }
        if (i > 0 && !(t[i] > t[i - 1])) {
            if (bad_index) *bad_index = i;
            return FMU_SPLINE_E_TIMES;
        }
    }
    for (k = 0; k < dim; k++) {
        if ((start == FMU_SPLINE_CLAMPED && (!d_start || !fmu_spline_finite(d_start[k]))) ||
            (end == FMU_SPLINE_CLAMPED && (!d_end || !fmu_spline_finite(d_end[k])))) {
            if (bad_index)
                *bad_index = (start == FMU_SPLINE_CLAMPED && (!d_start || !fmu_spline_finite(d_start[k]))) ? 0 : n - 1;
            return FMU_SPLINE_E_NONFINITE;
        }
    }

    for (i = 0; i < n - 1; i++) h[i] = t[i + 1] - t[i];
    s->n = n;
    s->dim = dim;
    memcpy(s->t, t, (size_t)n * sizeof(double));

    for (k = 0; k < dim; k++) {
        /* assemble the tridiagonal system for axis k */
        for (i = 1; i < n - 1; i++) {
            double yl = y[(i - 1) * dim + k], yc = y[i * dim + k], yr = y[(i + 1) * dim + k];
            sub[i] = h[i - 1];
            diag[i] = 2.0 * (h[i - 1] + h[i]);
            sup[i] = h[i];
            rhs[i] = 6.0 * ((yr - yc) / h[i] - (yc - yl) / h[i - 1]);
        }
        sub[0] = 0.0;
        if (start == FMU_SPLINE_CLAMPED) {
            diag[0] = 2.0 * h[0];
            sup[0] = h[0];
            rhs[0] = 6.0 * ((y[dim + k] - y[k]) / h[0] - d_start[k]);
        } else {
            diag[0] = 1.0;
            sup[0] = 0.0;
            rhs[0] = 0.0;
        }
        sup[n - 1] = 0.0;
        if (end == FMU_SPLINE_CLAMPED) {
            sub[n - 1] = h[n - 2];
            diag[n - 1] = 2.0 * h[n - 2];
            rhs[n - 1] = 6.0 * (d_end[k] - (y[(n - 1) * dim + k] - y[(n - 2) * dim + k]) / h[n - 2]);
        } else {
            sub[n - 1] = 0.0;
            diag[n - 1] = 1.0;
            rhs[n - 1] = 0.0;
        }
        /* Thomas algorithm: forward sweep, back substitution */
        cp[0] = sup[0] / diag[0];
        m[0] = rhs[0] / diag[0];
        for (i = 1; i < n; i++) {
            double den = diag[i] - sub[i] * cp[i - 1];
            cp[i] = sup[i] / den;
            m[i] = (rhs[i] - sub[i] * m[i - 1]) / den;
        }
        for (i = n - 2; i >= 0; i--) m[i] -= cp[i] * m[i + 1];

        for (i = 0; i < n - 1; i++) {
            double y0 = y[i * dim + k], y1 = y[(i + 1) * dim + k];
            s->c[i][k][0] = y0;
            s->c[i][k][1] = (y1 - y0) / h[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0;
            s->c[i][k][2] = 0.5 * m[i];
            s->c[i][k][3] = (m[i + 1] - m[i]) / (6.0 * h[i]);
        }
    }
    return FMU_SPLINE_OK;
}

int fmu_spline_segment(const FmuSpline *s, double t) {
    int lo, hi;
    if (s->n < 2) return -1;
    if (t < s->t[0]) return -1;
    if (t > s->t[s->n - 1]) return s->n - 1;
    lo = 0;
    hi = s->n - 2;
    while (lo < hi) { /* largest i with t_i <= t, capped at n-2 */
        int mid = (lo + hi + 1) / 2;
        if (s->t[mid] <= t)
            lo = mid;
        else
            hi = mid - 1;
    }
    return lo;
}

int fmu_spline_eval(const FmuSpline *s, double t, double *pos, double *vel, double *acc) {
    int seg = fmu_spline_segment(s, t);
    int k;
    if (s->n < 2) {
        for (k = 0; k < FMU_SPLINE_DIM; k++) {
            if (pos) pos[k] = 0.0;
            if (vel) vel[k] = 0.0;
            if (acc) acc[k] = 0.0;
        }
        return -1;
    }
    for (k = 0; k < s->dim; k++) {
        if (seg < 0 || seg > s->n - 2) {
            /* linear extrapolation at the end slope */
            int before = seg < 0;
            int i = before ? 0 : s->n - 2;
            double te = before ? s->t[0] : s->t[s->n - 1];
            const double *c = s->c[i][k];
            double he = te - s->t[i];
            double ye = c[0] + he * (c[1] + he * (c[2] + he * c[3]));
            double ve = c[1] + he * (2.0 * c[2] + 3.0 * he * c[3]);
            if (pos) pos[k] = ye + ve * (t - te);
            if (vel) vel[k] = ve;
            if (acc) acc[k] = 0.0;
        } else {
            const double *c = s->c[seg][k];
            double dt = t - s->t[seg];
            if (pos) pos[k] = c[0] + dt * (c[1] + dt * (c[2] + dt * c[3]));
            if (vel) vel[k] = c[1] + dt * (2.0 * c[2] + 3.0 * dt * c[3]);
            if (acc) acc[k] = 2.0 * c[2] + 6.0 * dt * c[3];
        }
    }
    return seg;
}
