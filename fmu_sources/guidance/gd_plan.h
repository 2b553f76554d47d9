/*
 * gd_plan.h -- the 4-D flight plan of the guidance FMU: waypoints (north, east, altitude, time of
 * arrival) -> time-parameterised cubic spline R^D(t), V^D(t), a^D(t) in NED (docs/guidance.md, "Flight
 * plan"), feasibility checks, the next-waypoint index.
 *
 * Knots: at initialisation (and for any re-plan taken before the first waypoint's time) the knots are
 * the waypoints as given. A re-plan taken later starts from the aircraft's current state: knot 0 is
 * (t_now, current position) and the remaining knots are the waypoints more than GD_REPLAN_MIN_LEAD
 * seconds ahead. Start: clamped to the aircraft's current inertial velocity. End: natural (zero
 * acceleration), which joins C2-continuously the straight flight at the last velocity that follows.
 *
 * Plain data (fits in ModelState, copied into saved FMU states); no allocation.
 */
#ifndef GD_PLAN_H
#define GD_PLAN_H

#include <stddef.h>
#include <stdint.h>
#include "fmu_spline.h"

#define GD_MAX_WP 32
#define GD_REPLAN_MIN_LEAD 5.0 /* s: a waypoint closer than this ahead of a re-plan counts as passed */
#define GD_SPEED_SAMPLES 32    /* ground-speed checks per leg (speed is quadratic in t on a leg) */
#define GD_SHAPE_FRACTION 0.5  /* where in the first leg the shaping knot sits */
#define GD_SHAPE_MAX_TIME 30.0 /* s: ... but at most this long after the start */

/* plan_status values (also the return codes of gd_plan_build) */
enum {
    GD_PLAN_OK = 1,         /* accepted and flying */
    GD_PLAN_NONE = 0,       /* no plan: straight flight at the velocity of the moment the plan ended */
    GD_PLAN_E_COUNT = -1,   /* fewer than two waypoints (or more than GD_MAX_WP) */
    GD_PLAN_E_TIMES = -2,   /* waypoint times not strictly increasing */
    GD_PLAN_E_VALUE = -3,   /* a waypoint value is NaN or infinite */
    GD_PLAN_E_SLOW = -4,    /* required airspeed below the envelope (airspeed_min) on a leg */
    GD_PLAN_E_FAST = -5,    /* required airspeed above the envelope (airspeed_max) on a leg */
    GD_PLAN_E_LOAD = -6,    /* required load factor above load_factor_max on a leg */
    GD_PLAN_E_PAST = -7     /* re-plan: no waypoint lies more than GD_REPLAN_MIN_LEAD s ahead */
};

typedef struct {
    double v_min, v_max; /* airspeed envelope, m/s (still air: airspeed = ground speed, Eq. 16) */
    double n_max;        /* admissible load factor |a - g|/g */
    double g;            /* m/s^2 */
} GdPlanLimits;

typedef struct {
    int32_t n_wp;        /* waypoints of the accepted plan (0 = no plan, straight flight) */
    int32_t first_wp;    /* 0-based waypoint index of the first waypoint knot */
    int32_t start_knot;  /* 1 when knot 0 is the aircraft's state at a re-plan */
    int32_t shape_knot;  /* 1 when knot 1 is the shaping knot that matches the start acceleration */
    int32_t revision;    /* plan_revision this plan was accepted under */
    double t_built;      /* time the plan was built */
    double wp_north[GD_MAX_WP], wp_east[GD_MAX_WP], wp_alt[GD_MAX_WP], wp_time[GD_MAX_WP];
    FmuSpline sp;        /* axes north, east, down */
} GdPlan;

/* Build and check a plan from n waypoints at time t_now with the aircraft at pos (NED, m) flying vel
 * (NED, m/s). When acc (NED, m/s^2) is not NULL the spline also starts with that acceleration: a
 * shaping knot (not a waypoint) is inserted in the first leg, GD_SHAPE_FRACTION of the way along it
 * (at most GD_SHAPE_MAX_TIME after its start), at the position that gives y''(t_0) = acc. The
 * guidance passes the current reference acceleration (zero from trim), so the attitude reference
 * does not step when a plan starts. Returns GD_PLAN_OK, GD_PLAN_NONE (n == 0: a straight-flight plan is built) or a negative
 * code; then *p is untouched, *bad_leg is the 1-based index of the waypoint that ends the rejected
 * leg (0 when no leg is at fault) and msg holds a sentence naming the leg. */
int gd_plan_build(GdPlan *p, int n, const double *wp_north, const double *wp_east, const double *wp_alt,
                  const double *wp_time, double t_now, const double pos[3], const double vel[3],
                  const double *acc, const GdPlanLimits *lim, int *bad_leg, char *msg, size_t msg_len);

/* Straight flight from pos at vel from t_now on (no plan). */
void gd_plan_hold(GdPlan *p, double t_now, const double pos[3], const double vel[3]);

/* Reference position, velocity, acceleration (NED) at time t; any output may be NULL. */
void gd_plan_eval(const GdPlan *p, double t, double pos[3], double vel[3], double acc[3]);

/* 1-based index (in the submitted numbering) of the next waypoint at time t: the first one whose time
 * is later than t, or n_wp once the last one's time has passed; 0 without a plan. */
int gd_plan_next_wp(const GdPlan *p, double t);

#endif
