/*
 * gd_model.c -- internal model adapter over airframe.h (see gd_model.h).
 */
#include "gd_model.h"

#include <math.h>
#include <string.h>

#include "fmu_vec.h"

void gd_model_setup(GdModel *m, const AfParams *p, const GdMismatch *mm) {
    AfParams *a = &m->af;
    *a = *p;
    a->CL_0 *= mm->force;
    a->CL_alpha *= mm->force;
    a->CL_alphadot *= mm->force;
    a->CL_q *= mm->force;
    a->CL_de *= mm->force;
    a->CL_mach *= mm->force;
    a->CD_0 *= mm->force;
    a->CD_k *= mm->force;
    a->CD_de *= mm->force;
    a->CD_mach *= mm->force;
    a->CY_beta *= mm->force;
    a->CY_p *= mm->force;
    a->CY_r *= mm->force;
    a->CY_da *= mm->force;
    a->CY_dr *= mm->force;
    a->Cm_0 *= mm->moment;
    a->Cm_alpha *= mm->moment;
    a->Cm_alphadot *= mm->moment;
    a->Cm_q *= mm->moment;
    a->Cm_mach *= mm->moment;
    a->Cl_beta *= mm->moment;
    a->Cl_p *= mm->moment;
    a->Cl_r *= mm->moment;
    a->Cn_beta *= mm->moment;
    a->Cn_p *= mm->moment;
    a->Cn_r *= mm->moment;
    a->Cm_de *= mm->control;
    a->Cl_da *= mm->control;
    a->Cl_dr *= mm->control;
    a->Cn_da *= mm->control;
    a->Cn_dr *= mm->control;
    a->Ixx *= mm->inertia;
    a->Iyy *= mm->inertia;
    a->Izz *= mm->inertia;
    a->Ixz *= mm->inertia;
    a->thrust_max_sl *= mm->thrust;
}

void gd_model_steady(const GdModel *m, double V, double alpha, double beta, double h, const double w[3], double de,
                     double da, double dr, double thrust, double f[3], double Mo[3]) {
    const AfParams *p = &m->af;
    double T, P, rho, a_s;
    AfCoeffs c;
    double qS, ci, si;
    af_atmosphere(h, &T, &P, &rho, &a_s);
    af_aero_coeffs(p, alpha, beta, V / a_s, V, w, 0.0, de, da, dr, &c);
    qS = 0.5 * rho * V * V * p->wing_area;
    /* thrust line as in af_derivatives: inclined thrust_incidence, thrust_offset_z below the c.g. */
    ci = cos(p->thrust_incidence);
    si = sin(p->thrust_incidence);
    f[0] = (qS * c.CX + thrust * ci) / p->mass;
    f[1] = qS * c.CY / p->mass;
    f[2] = (qS * c.CZ - thrust * si) / p->mass;
    Mo[0] = qS * p->span * c.Cl_body;
    Mo[1] = qS * p->chord * c.Cm + p->thrust_offset_z * thrust * ci;
    Mo[2] = qS * p->span * c.Cn_body;
}

void gd_model_state(double airspeed, double alpha, double beta, double altitude, double phi, double theta, double psi,
                    double p, double q, double r, double de, double da, double dr, double thrust, double x[AF_NX]) {
    memset(x, 0, sizeof(double) * AF_NX);
    x[AF_X_D] = -altitude;
    x[AF_X_U] = airspeed * cos(alpha) * cos(beta);
    x[AF_X_V] = airspeed * sin(beta);
    x[AF_X_W] = airspeed * sin(alpha) * cos(beta);
    fv_quat_from_euler(phi, theta, psi, &x[AF_X_Q0]);
    x[AF_X_P] = p;
    x[AF_X_Q] = q;
    x[AF_X_R] = r;
    x[AF_X_DE] = de;
    x[AF_X_DA] = da;
    x[AF_X_DR] = dr;
    x[AF_X_DT] = 0.5;
    x[AF_X_THRUST] = thrust;
}

int gd_model_wdot(const GdModel *m, const double x[AF_NX], double wdot[3]) {
    AfInputs u;
    double xdot[AF_NX];
    int rc;
    memset(&u, 0, sizeof(u));
    u.elevator_cmd = x[AF_X_DE];
    u.aileron_cmd = x[AF_X_DA];
    u.rudder_cmd = x[AF_X_DR];
    u.throttle_cmd = x[AF_X_DT];
    rc = af_derivatives(&m->af, x, &u, xdot, NULL);
    wdot[0] = xdot[AF_X_P];
    wdot[1] = xdot[AF_X_Q];
    wdot[2] = xdot[AF_X_R];
    return rc;
}

double gd_model_throttle_for(const GdModel *m, double thrust, double altitude) {
    double T, P, rho, a_s, tmax;
    af_atmosphere(altitude, &T, &P, &rho, &a_s);
    tmax = af_thrust_max(&m->af, rho);
    if (!(tmax > 0.0)) return 0.0;
    return fv_clamp(thrust / tmax, 0.0, 1.0);
}
