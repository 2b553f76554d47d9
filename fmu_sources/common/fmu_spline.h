/*
 * fmu_spline.h -- time-parameterised cubic spline through knots (t_i, y_i), up to FMU_SPLINE_DIM
 * axes sharing one time grid (the guidance uses north, east, down over the waypoint times).
 *
 * Each segment i, t in [t_i, t_{i+1}], dt = t - t_i:
 *     y(t) = c0 + c1 dt + c2 dt^2 + c3 dt^3      (per axis)
 * C2-continuous at the interior knots; the moment (second-derivative) formulation, e.g. de Boor,
 * "A Practical Guide to Splines", ch. IV, solved with the Thomas algorithm (the system is strictly
 * diagonally dominant for increasing knots, so no pivoting is needed).
 *
 * Boundary conditions, per end:
 *   FMU_SPLINE_CLAMPED  first derivative given (scipy CubicSpline bc_type (1, value))
 *   FMU_SPLINE_NATURAL  second derivative zero (scipy bc_type "natural")
 *
 * Outside [t_0, t_{n-1}] the evaluation extrapolates linearly: position continues at the end
 * velocity, acceleration is zero ("straight flight at the first / last velocity").
 *
 * Plain data, no pointers, no allocation: a spline can live in a model's ModelState and is copied
 * byte for byte into a saved FMU state.
 */
#ifndef FMU_SPLINE_H
#define FMU_SPLINE_H

#include <stdint.h>

#define FMU_SPLINE_MAX_KNOTS 40
#define FMU_SPLINE_DIM 3

typedef enum { FMU_SPLINE_NATURAL = 0, FMU_SPLINE_CLAMPED = 1 } FmuSplineEnd;

typedef struct {
    int32_t n; /* number of knots (>= 2 once built, 0 = empty) */
    int32_t dim; /* number of axes (1..FMU_SPLINE_DIM) */
    double t[FMU_SPLINE_MAX_KNOTS];
    double c[FMU_SPLINE_MAX_KNOTS - 1][FMU_SPLINE_DIM][4];
} FmuSpline;

/* Result codes of fmu_spline_build. */
enum {
    FMU_SPLINE_OK = 0,
    FMU_SPLINE_E_COUNT = -1, /* n < 2 or n > FMU_SPLINE_MAX_KNOTS, or dim out of range */
    FMU_SPLINE_E_TIMES = -2, /* t not strictly increasing (*bad_index = i such that t[i] <= t[i-1]) */
    FMU_SPLINE_E_NONFINITE = -3 /* a knot, value or end slope is NaN/inf (*bad_index = knot) */
};

/* Build the spline. y is row-major n x dim (y[i*dim + k]). d_start / d_end hold dim end slopes and
 * are only read for a CLAMPED end (may be NULL otherwise). bad_index (may be NULL) receives the
 * offending knot index on failure. On failure *s is left empty (n = 0). */
int fmu_spline_build(FmuSpline *s, int n, int dim, const double *t, const double *y, FmuSplineEnd start,
                     const double *d_start, FmuSplineEnd end, const double *d_end, int *bad_index);

/* Segment index used for time t: 0..n-2, -1 before t_0, n-1 after t_{n-1} (binary search). */
int fmu_spline_segment(const FmuSpline *s, double t);

/* Position, velocity and acceleration at t (any of the outputs may be NULL; each has dim values).
 * Returns the segment index as fmu_spline_segment. */
int fmu_spline_eval(const FmuSpline *s, double t, double *pos, double *vel, double *acc);

#endif
