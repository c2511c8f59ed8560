/* Mission 1 (point stabilization, paper §IV-A) as a C-only closed loop: the generated
 * model (generated/c/qrm_model.c, the plant M q'' + C q' + G = tau + [tau_dL; 0]) and the
 * exported controller (python -m runtime export-controller), nothing else (no Python, no
 * CasADi runtime).  Same integrator as runtime.simulate("point-stabilization",
 * method="rk4", dt=0.0005): classical RK4 on x = [q, q', z], the law evaluated at every
 * stage with the reference at the stage's time.
 *
 *   mission1 [TRAJ [DURATION [sampled]]]   TRAJ: binary float64 rows [t, eta0 (3), eta_ee (3)]
 *                                at every step ("-": none); DURATION in s (default 20).
 *   "sampled": the flight-computer loop instead: qrm_controller_step once per step (the
 *   law held over it, the observer integrated by the controller), the plant alone by RK4.
 * Prints the final CoM and end-effector errors.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qrm_model.h"
#include "qrm_controller.h"

#define NQ QRM_CTRL_NQ
#define NX (2 * NQ + 3)
#define DT 0.0005

typedef char qrm_example_sizes[(NQ == QRM_NQ && QRM_CTRL_NP == QRM_NP && QRM_CTRL_NR == 3) ? 1 : -1];

static const double EE_TARGET[3] = {5.0, 6.0, 1.0};          /* m */
static const double DISTURBANCE[3] = {1.0, 1.0, 0.8};        /* N, tau_dL */
static const double COM0[3] = {0.0, 0.0, 1.0};               /* m, eta_qm(0) */
static const double ZETA0[5] = {0.3141592653589793, 0.28559933214452665, 0.0,   /* pi/10, pi/11, 0 */
                                0.7853981633974483, 0.0};                       /* pi/4, 0 */

/* The mission's reference at t: the end-effector setpoint (zero derivatives) and the
 * shape references yaw = 0, theta1 = t (w = 1 rad/s), theta2 = 0 with derivatives 0..4. */
static void reference_at(double t, qrm_reference_sample *r)
{
    memset(r, 0, sizeof *r);
    r->ee[0][0] = (qrm_real)EE_TARGET[0];
    r->ee[0][1] = (qrm_real)EE_TARGET[1];
    r->ee[0][2] = (qrm_real)EE_TARGET[2];
    r->shape[0][1] = (qrm_real)t;
    r->shape[1][1] = 1;
}

typedef struct {
    qrm_controller_state ctrl;
    double pp[QRM_NP];       /* the plant's parameters */
} loop_t;

/* x' = [q', q'', z'] at time t. */
static int rhs(loop_t *L, double t, const double *x, double *xdot, double *com_ref)
{
    qrm_reference_sample ref;
    qrm_controller_output out;
    qrm_real q[NQ], qd[NQ], z[3], dref[QRM_CTRL_NDREF];
    double tau[NQ];
    int i, rc;
    for (i = 0; i < NQ; ++i) {
        q[i] = (qrm_real)x[i];
        qd[i] = (qrm_real)x[NQ + i];
    }
    for (i = 0; i < 3; ++i) z[i] = (qrm_real)x[2 * NQ + i];
    reference_at(t, &ref);
    if ((rc = qrm_controller_reference(&L->ctrl, &ref, dref)) != QRM_CTRL_OK) return rc;
    if ((rc = qrm_controller_eval(&L->ctrl, q, qd, z, dref, &out)) != QRM_CTRL_OK) return rc;
    for (i = 0; i < NQ; ++i) tau[i] = (double)out.tau[i] + (i < 3 ? DISTURBANCE[i] : 0.0);
    for (i = 0; i < NQ; ++i) xdot[i] = x[NQ + i];
    qrm_forward_dynamics(x, x + NQ, tau, L->pp, xdot + NQ);
    for (i = 0; i < 3; ++i) xdot[2 * NQ + i] = (double)out.zdot[i];
    if (com_ref)
        for (i = 0; i < 3; ++i) com_ref[i] = (double)dref[i];
    return QRM_CTRL_OK;
}

/* The plant alone with a held generalized force (sampled mode): x' = [q', q'', 0]. */
static void plant_rhs(const loop_t *L, const double *x, const double *tau_c, double *xdot)
{
    double tau[NQ];
    int i;
    for (i = 0; i < NQ; ++i) tau[i] = tau_c[i] + (i < 3 ? DISTURBANCE[i] : 0.0);
    for (i = 0; i < NQ; ++i) xdot[i] = x[NQ + i];
    qrm_forward_dynamics(x, x + NQ, tau, L->pp, xdot + NQ);
    for (i = 0; i < 3; ++i) xdot[2 * NQ + i] = 0;
}

static void write_row(FILE *f, double t, const double *x, const double *pp)
{
    double row[7];
    row[0] = t;
    row[1] = x[0];
    row[2] = x[1];
    row[3] = x[2];
    qrm_end_effector(x, pp, row + 4);
    fwrite(row, sizeof row, 1, f);
}

int main(int argc, char **argv)
{
    loop_t L;            /* the controller state is the caller's (here: main's stack) */
    qrm_controller_params prm;
    qrm_reference_sample ref0;
    qrm_real q0[NQ], qd0[NQ];
    double x[NX], k1[NX], k2[NX], k3[NX], k4[NX], xs[NX], off[3], qs[NQ], com[3], com_ref[3], ee[3];
    double duration = argc > 2 ? atof(argv[2]) : 20.0, h = DT;
    long n = (long)floor(duration / DT + 0.5), k;
    FILE *traj = NULL;
    int i, rc, sampled = argc > 3 && strcmp(argv[3], "sampled") == 0;

    if (argc > 1 && strcmp(argv[1], "-") != 0 && !(traj = fopen(argv[1], "wb"))) {
        fprintf(stderr, "mission1: cannot write %s\n", argv[1]);
        return 1;
    }
    qrm_default_params(L.pp);
    qrm_controller_default_params(&prm);   /* the exported gains; nominal model = the plant's */
    /* x(0): eta0 = eta_qm(0) - offset(zeta0), zero velocities. */
    memset(qs, 0, sizeof qs);
    for (i = 0; i < 5; ++i) qs[3 + i] = ZETA0[i];
    qrm_system_com(qs, L.pp, off);
    memset(x, 0, sizeof x);
    for (i = 0; i < 3; ++i) x[i] = COM0[i] - off[i];
    for (i = 0; i < 5; ++i) x[3 + i] = ZETA0[i];
    for (i = 0; i < NQ; ++i) {
        q0[i] = (qrm_real)x[i];
        qd0[i] = 0;
    }
    reference_at(0.0, &ref0);
    if ((rc = qrm_controller_init(&L.ctrl, &prm, 0, q0, qd0, &ref0)) != QRM_CTRL_OK) {
        fprintf(stderr, "mission1: qrm_controller_init failed (%d)\n", rc);
        return 1;
    }
    for (i = 0; i < 3; ++i) x[2 * NQ + i] = (double)L.ctrl.z[i];   /* z(0) = -gamma m S_l(0) */

    for (k = 0; k <= n; ++k) {       /* log row k: the state at t_k = k h (n + 1 rows) */
        double t = (double)(2 * k) * (h / 2), tm = (double)(2 * k + 1) * (h / 2), te = (double)(2 * k + 2) * (h / 2);
        if (traj) write_row(traj, t, x, L.pp);
        if (k == n) break;
        if (sampled) {                /* one controller step per period, the force held */
            qrm_reference_sample ref;
            qrm_controller_output out;
            qrm_real qm[NQ], qdm[NQ];
            double tau[NQ];
            for (i = 0; i < NQ; ++i) {
                qm[i] = (qrm_real)x[i];
                qdm[i] = (qrm_real)x[NQ + i];
            }
            reference_at(t, &ref);
            if ((rc = qrm_controller_step(&L.ctrl, (qrm_real)t, qm, qdm, &ref, (qrm_real)h, &out)) != QRM_CTRL_OK) break;
            for (i = 0; i < NQ; ++i) tau[i] = (double)out.tau[i];
            plant_rhs(&L, x, tau, k1);
            for (i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k1[i];
            plant_rhs(&L, xs, tau, k2);
            for (i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k2[i];
            plant_rhs(&L, xs, tau, k3);
            for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
            plant_rhs(&L, xs, tau, k4);
            for (i = 0; i < NX; ++i) x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
            for (i = 0; i < 3; ++i) x[2 * NQ + i] = (double)L.ctrl.z[i];
            continue;
        }
        if ((rc = rhs(&L, t, x, k1, NULL)) != QRM_CTRL_OK) break;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k1[i];
        if ((rc = rhs(&L, tm, xs, k2, NULL)) != QRM_CTRL_OK) break;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k2[i];
        if ((rc = rhs(&L, tm, xs, k3, NULL)) != QRM_CTRL_OK) break;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
        if ((rc = rhs(&L, te, xs, k4, NULL)) != QRM_CTRL_OK) break;
        for (i = 0; i < NX; ++i) x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    if (traj) fclose(traj);
    if (k < n) {
        fprintf(stderr, "mission1: non-finite controller output at t = %.4f s\n", (double)k * h);
        return 1;
    }
    rhs(&L, (double)(2 * n) * (h / 2), x, k1, com_ref);
    qrm_system_com(x, L.pp, com);
    qrm_end_effector(x, L.pp, ee);
    printf("mission 1 (C, %s controller%s, rk4 dt = %g s, %.2f s): final CoM error %.6f m, EE error %.6f m\n",
           QRM_CTRL_FLOAT32 ? "float32" : "float64", sampled ? " sampled at 1/dt" : "", h, (double)n * h,
           sqrt((com[0] - com_ref[0]) * (com[0] - com_ref[0]) + (com[1] - com_ref[1]) * (com[1] - com_ref[1])
                + (com[2] - com_ref[2]) * (com[2] - com_ref[2])),
           sqrt((ee[0] - EE_TARGET[0]) * (ee[0] - EE_TARGET[0]) + (ee[1] - EE_TARGET[1]) * (ee[1] - EE_TARGET[1])
                + (ee[2] - EE_TARGET[2]) * (ee[2] - EE_TARGET[2])));
    return 0;
}
