/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_controller.h.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* The observer-based controller (NDOBC) of model "paper" as a freestanding C99 library.
 *
 * Generic API, rendered by python -m derive generate; every size comes from
 * qrm_controller_config.h, which `python -m runtime export-controller` writes together with
 * qrm_controller_casadi.c (the CasADi code of Algorithm 1 and of the control law) and a
 * copy of this file and qrm_controller.c.  Build: cc -std=c99 -c qrm_controller.c
 * qrm_controller_casadi.c; link -lm (sqrt, sin, cos, atan2 only; the float32 export: sqrtf,
 * sinf, cosf, atan2f).
 *
 * Pure C99: no heap, no mutable static data, re-entrant (every work array is in the
 * caller's qrm_controller_state).  qrm_real is double, or float in a --float32 export.
 *
 * Units SI; q = [eta0 (3, m), roll, pitch, yaw (rad), joints (rad)], q' its rates, in
 * the model's layout (generated/layout.json).  Typical use, every control period dt:
 *
 *     qrm_controller_params prm;  qrm_controller_state st;  qrm_controller_output out;
 *     qrm_controller_default_params(&prm);              (the exported gains and nominal model)
 *     qrm_controller_init(&st, &prm, q, qd, &ref0);     (z(0) so that tau_hat(0) = 0)
 *     loop: fill ref at t; qrm_controller_step(&st, t, q, qd, &ref, dt, &out);  apply out.
 *
 * qrm_controller_step holds the law over the period and integrates the observer state by
 * explicit Euler.  A caller that integrates z itself (e.g. a simulation with RK4, the law
 * evaluated at every stage, as in runtime.simulate) calls qrm_controller_reference and
 * qrm_controller_eval and integrates out.zdot.
 */
#ifndef QRM_CONTROLLER_H
#define QRM_CONTROLLER_H

#include "qrm_controller_config.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef casadi_real qrm_real;

#define QRM_CTRL_OK 0
#define QRM_CTRL_EGAINS (-1)     /* a gain is not a finite positive number */
#define QRM_CTRL_ENONFINITE (-2) /* a non-finite input or output */
#define QRM_CTRL_EARG (-3)       /* a NULL pointer or dt <= 0 */

/* Controller parameters, all run-time inputs: the gains (qrm_controller_default_params
 * gives the exported mission's; each must be a finite positive number, else init returns
 * QRM_CTRL_EGAINS -- Theorem 1's conditions are the caller's to check) and p, the nominal
 * model's parameter vector (layout param_names order).  Copied into the state by init. */
typedef struct {
    qrm_real K_l_bar[3];             /* locked gain, K_l = I/(2 eps1) + K_l_bar */
    qrm_real K_s_bar[QRM_CTRL_NS];   /* shape gain, K_s = eps2/2 I + K_s_bar (roll, pitch, yaw, joints) */
    qrm_real lambda_l[3];
    qrm_real lambda_s[QRM_CTRL_NS];
    qrm_real gamma;                  /* observer gain gamma_l */
    qrm_real eps1, eps2;
    qrm_real p[QRM_CTRL_NP];         /* the nominal model's parameters */
} qrm_controller_params;

/* A reference sample at one time, filled by the caller: the end-effector target and its
 * time derivatives 0..4, and the shape references (yaw, then every joint) with theirs
 * (runtime.control.references row layout; a setpoint has zero derivatives). */
typedef struct {
    qrm_real ee[5][3];
    qrm_real shape[5][QRM_CTRL_NR];
} qrm_reference_sample;

/* Controller state: the observer state z and the work arrays of the CasADi code. */
typedef struct {
    qrm_real z[3];
    qrm_real t;                       /* time of the last step's end */
    qrm_real p[QRM_CTRL_NP];
    qrm_real gains[QRM_CTRL_NG];      /* the params' gains, runtime.control.gains.GAIN_ORDER */
    qrm_real ref[QRM_CTRL_NREF];      /* the last reference row */
    qrm_real dref[QRM_CTRL_NDREF];    /* its Algorithm-1 row */
    const qrm_real *arg[QRM_CTRL_SZ_ARG];
    qrm_real *res[QRM_CTRL_SZ_RES];
    casadi_int iw[QRM_CTRL_SZ_IW];
    qrm_real w[QRM_CTRL_SZ_W];
} qrm_controller_state;

/* What the vehicle applies. */
typedef struct {
    qrm_real tau[QRM_CTRL_NQ];        /* generalized force [tau_L (3); u_Phi (3); joint torques] */
    qrm_real thrust;                  /* u_t, N */
    qrm_real tau_b[3];                /* body torques, N m */
    qrm_real rotor_speed_sq[4];       /* Remark 2's mixer, rad^2/s^2 (zero without [actuators]) */
    qrm_real rotor_speed[4];          /* sqrt(max(rotor_speed_sq, 0)), rad/s */
    qrm_real tau_hat[3];              /* the observer's disturbance estimate, N */
    qrm_real zdot[3];                 /* the observer state's rate */
} qrm_controller_output;

/* The exported gains and nominal parameters. */
void qrm_controller_default_params(qrm_controller_params *prm);

/* Set the state from the first measurement and reference: z(0) = -gamma m S_l(0), so that
 * tau_hat(0) = 0 (runtime.simulation.state.initial_state).  Returns QRM_CTRL_OK or an error. */
int qrm_controller_init(qrm_controller_state *st, const qrm_controller_params *prm, qrm_real t0,
                        const qrm_real q[QRM_CTRL_NQ], const qrm_real qd[QRM_CTRL_NQ],
                        const qrm_reference_sample *ref0);

/* Algorithm 1 with derivatives: a reference sample -> its derived row (CoM reference and
 * derivatives 0..4, shape references 0..2, end-effector target), QRM_CTRL_NDREF reals. */
int qrm_controller_reference(qrm_controller_state *st, const qrm_reference_sample *ref,
                             qrm_real dref[QRM_CTRL_NDREF]);

/* The law at a given observer state z and derived row (no state change but work arrays). */
int qrm_controller_eval(qrm_controller_state *st, const qrm_real q[QRM_CTRL_NQ],
                        const qrm_real qd[QRM_CTRL_NQ], const qrm_real z[3],
                        const qrm_real dref[QRM_CTRL_NDREF], qrm_controller_output *out);

/* One control period: Algorithm 1 on ref (the sample at t), the law at the measured q, q'
 * and st->z, then z += dt z' (explicit Euler) and st->t = t + dt. */
int qrm_controller_step(qrm_controller_state *st, qrm_real t, const qrm_real q[QRM_CTRL_NQ],
                        const qrm_real qd[QRM_CTRL_NQ], const qrm_reference_sample *ref, qrm_real dt,
                        qrm_controller_output *out);

#ifdef __cplusplus
}
#endif
#endif
