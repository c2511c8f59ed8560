/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_controller.c.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* The controller API of model "paper" (qrm_controller.h), generic: sized by
 * qrm_controller_config.h.  Rendered by python -m derive generate. */
#include "qrm_controller.h"
#include <math.h>

/* The CasADi functions of qrm_controller_casadi.c. */
int QRM_CTRL_ALG(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int QRM_CTRL_LAW(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

/* The reference sample is the reference row, without padding. */
typedef char qrm_controller_reference_layout[
    sizeof(qrm_reference_sample) == QRM_CTRL_NREF * sizeof(qrm_real) ? 1 : -1];

static const qrm_real qrm_ctrl_k_l_bar[3] = QRM_CTRL_GAIN_K_L_BAR;
static const qrm_real qrm_ctrl_k_s_bar[QRM_CTRL_NS] = QRM_CTRL_GAIN_K_S_BAR;
static const qrm_real qrm_ctrl_lambda_l[3] = QRM_CTRL_GAIN_LAMBDA_L;
static const qrm_real qrm_ctrl_lambda_s[QRM_CTRL_NS] = QRM_CTRL_GAIN_LAMBDA_S;
static const qrm_real qrm_ctrl_nominal[QRM_CTRL_NP] = QRM_CTRL_NOMINAL_PARAMS;

static int qrm_ctrl_finite(qrm_real v) { return (v - v) == (v - v); }   /* false for inf, nan */

void qrm_controller_default_params(qrm_controller_params *prm)
{
    int i;
    for (i = 0; i < 3; ++i) {
        prm->K_l_bar[i] = qrm_ctrl_k_l_bar[i];
        prm->lambda_l[i] = qrm_ctrl_lambda_l[i];
    }
    for (i = 0; i < QRM_CTRL_NS; ++i) {
        prm->K_s_bar[i] = qrm_ctrl_k_s_bar[i];
        prm->lambda_s[i] = qrm_ctrl_lambda_s[i];
    }
    prm->gamma = (qrm_real)QRM_CTRL_GAIN_GAMMA;
    prm->eps1 = (qrm_real)QRM_CTRL_GAIN_EPS1;
    prm->eps2 = (qrm_real)QRM_CTRL_GAIN_EPS2;
    for (i = 0; i < QRM_CTRL_NP; ++i) prm->p[i] = qrm_ctrl_nominal[i];
}

static int qrm_ctrl_positive(qrm_real v) { return qrm_ctrl_finite(v) && v > 0; }

/* The params' gains into st->gains in runtime.control.gains.GAIN_ORDER (K_l_bar, K_s_bar,
 * lambda_l, lambda_s, gamma, eps1, eps2); 0 if one is not a finite positive number. */
static int qrm_ctrl_pack_gains(qrm_controller_state *st, const qrm_controller_params *prm)
{
    int i, k = 0, ok = 1;
    for (i = 0; i < 3; ++i) st->gains[k++] = prm->K_l_bar[i];
    for (i = 0; i < QRM_CTRL_NS; ++i) st->gains[k++] = prm->K_s_bar[i];
    for (i = 0; i < 3; ++i) st->gains[k++] = prm->lambda_l[i];
    for (i = 0; i < QRM_CTRL_NS; ++i) st->gains[k++] = prm->lambda_s[i];
    st->gains[k++] = prm->gamma;
    st->gains[k++] = prm->eps1;
    st->gains[k++] = prm->eps2;
    for (i = 0; i < k; ++i) ok = ok && qrm_ctrl_positive(st->gains[i]);
    return ok && k == QRM_CTRL_NG;
}

int qrm_controller_reference(qrm_controller_state *st, const qrm_reference_sample *ref,
                             qrm_real dref[QRM_CTRL_NDREF])
{
    int i, j, k = 0;
    if (!st || !ref || !dref) return QRM_CTRL_EARG;
    for (i = 0; i < 5; ++i)
        for (j = 0; j < 3; ++j) st->ref[k++] = ref->ee[i][j];
    for (i = 0; i < 5; ++i)
        for (j = 0; j < QRM_CTRL_NR; ++j) st->ref[k++] = ref->shape[i][j];
    st->arg[0] = st->ref;
    st->arg[1] = st->p;
    st->res[0] = dref;
    QRM_CTRL_ALG(st->arg, st->res, st->iw, st->w, 0);
    for (i = 0; i < QRM_CTRL_NDREF; ++i)
        if (!qrm_ctrl_finite(dref[i])) return QRM_CTRL_ENONFINITE;
    return QRM_CTRL_OK;
}

int qrm_controller_eval(qrm_controller_state *st, const qrm_real q[QRM_CTRL_NQ],
                        const qrm_real qd[QRM_CTRL_NQ], const qrm_real z[3],
                        const qrm_real dref[QRM_CTRL_NDREF], qrm_controller_output *out)
{
    int i, ok = 1;
    if (!st || !q || !qd || !z || !dref || !out) return QRM_CTRL_EARG;
    st->arg[0] = q;
    st->arg[1] = qd;
    st->arg[2] = z;
    st->arg[3] = dref;
    st->arg[4] = st->p;
    st->arg[5] = st->gains;
    st->res[0] = out->tau;
    st->res[1] = out->zdot;
    st->res[2] = &out->thrust;
    st->res[3] = out->tau_b;
    st->res[4] = out->rotor_speed_sq;
    st->res[5] = out->tau_hat;
    QRM_CTRL_LAW(st->arg, st->res, st->iw, st->w, 0);
    for (i = 0; i < 4; ++i) {
        qrm_real w2 = out->rotor_speed_sq[i];
        out->rotor_speed[i] = w2 > 0 ? QRM_SQRT(w2) : 0;
    }
    for (i = 0; i < QRM_CTRL_NQ; ++i) ok = ok && qrm_ctrl_finite(out->tau[i]);
    for (i = 0; i < 3; ++i) ok = ok && qrm_ctrl_finite(out->zdot[i]);
    return ok ? QRM_CTRL_OK : QRM_CTRL_ENONFINITE;
}

int qrm_controller_init(qrm_controller_state *st, const qrm_controller_params *prm, qrm_real t0,
                        const qrm_real q[QRM_CTRL_NQ], const qrm_real qd[QRM_CTRL_NQ],
                        const qrm_reference_sample *ref0)
{
    static const qrm_real zero[3] = {0, 0, 0};
    qrm_controller_output out;
    int i, rc;
    if (!st || !prm || !q || !qd || !ref0) return QRM_CTRL_EARG;
    if (!qrm_ctrl_pack_gains(st, prm)) return QRM_CTRL_EGAINS;
    for (i = 0; i < QRM_CTRL_NP; ++i) st->p[i] = prm->p[i];
    st->t = t0;
    rc = qrm_controller_reference(st, ref0, st->dref);
    if (rc != QRM_CTRL_OK) return rc;
    rc = qrm_controller_eval(st, q, qd, zero, st->dref, &out);   /* tau_hat at z = 0: gamma m S_l */
    for (i = 0; i < 3; ++i) st->z[i] = QRM_CTRL_OBSERVER ? -out.tau_hat[i] : 0;
    return rc;
}

int qrm_controller_step(qrm_controller_state *st, qrm_real t, const qrm_real q[QRM_CTRL_NQ],
                        const qrm_real qd[QRM_CTRL_NQ], const qrm_reference_sample *ref, qrm_real dt,
                        qrm_controller_output *out)
{
    int i, rc;
    if (!st || !(dt > 0)) return QRM_CTRL_EARG;
    rc = qrm_controller_reference(st, ref, st->dref);
    if (rc != QRM_CTRL_OK) return rc;
    rc = qrm_controller_eval(st, q, qd, st->z, st->dref, out);
    if (rc != QRM_CTRL_OK) return rc;
    for (i = 0; i < 3; ++i) st->z[i] += dt * out->zdot[i];
    st->t = t + dt;
    return QRM_CTRL_OK;
}
