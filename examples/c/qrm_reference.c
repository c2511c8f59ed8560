/* See qrm_reference.h. */
#include "qrm_reference.h"

static const qrm_real NONIC[10] = {0, 0, 0, 0, 0, 126, -420, 540, -315, 70};
static const qrm_real QUINTIC[6] = {0, 0, 0, 10, -15, 6};

/* numpy.polynomial.polynomial.polyder(c, k) (c: n coefficients, n > k), in place. */
static int derivative(qrm_real *c, int n, int k)
{
    int i, j;
    for (i = 0; i < k; ++i) {
        --n;
        for (j = 1; j <= n; ++j) c[j - 1] = (qrm_real)j * c[j];
    }
    return n;
}

/* runtime.references.horner: polyval's operations. */
static qrm_real horner(const qrm_real *c, int n, qrm_real t)
{
    qrm_real acc;
    int i;
    if (n == 1) return c[0];
    acc = t * c[n - 1];
    acc += c[n - 2];
    for (i = n - 3; i >= 0; --i) {
        acc *= t;
        acc += c[i];
    }
    return acc;
}

/* The k-th derivative (k = 0..4) of the polynomial c (n coefficients) at t. */
static qrm_real poly_derivative(const qrm_real *c, int n, int k, qrm_real t)
{
    qrm_real d[QRM_REF_MAX_COEF];
    int i;
    if (k >= n || n > QRM_REF_MAX_COEF) return 0;
    for (i = 0; i < QRM_REF_MAX_COEF; ++i) d[i] = i < n ? c[i] : 0;
    return horner(d, derivative(d, n, k), t);
}

int qrm_reference_fill(const qrm_waypoints *ee, const qrm_polynomial shape[QRM_CTRL_NR], qrm_real t,
                       qrm_reference_sample *out)
{
    const qrm_real *P, *T, *blend;
    int i, j, k, n, nb, seg, hold = 1;
    if (!ee || !shape || !out || ee->n_points < 2 || !ee->points || !ee->times) return -1;
    if (ee->blend_order != QRM_REF_NONIC && ee->blend_order != QRM_REF_QUINTIC) return -1;
    for (j = 0; j < QRM_CTRL_NR; ++j)
        if (shape[j].n_coef < 1 || shape[j].n_coef > QRM_REF_MAX_COEF || !shape[j].coef) return -1;
    P = ee->points;
    T = ee->times;
    n = ee->n_points;
    for (i = 1; i < n; ++i)
        for (j = 0; j < 3; ++j) hold = hold && P[3 * i + j] == P[j];
    if (hold) {                                  /* a setpoint: p0, zero derivatives */
        for (k = 0; k < 5; ++k)
            for (j = 0; j < 3; ++j) out->ee[k][j] = k == 0 ? P[j] : 0;
    } else {
        qrm_real dT, v, rate, S[5];
        int count = 0;                           /* searchsorted(T, t, "right") */
        while (count < n && T[count] <= t) ++count;
        seg = count - 1;
        if (seg < 0) seg = 0;
        if (seg > n - 2) seg = n - 2;
        dT = T[seg + 1] - T[seg];
        v = (t - T[seg]) / dT;
        v = v < 0 ? 0 : (v > 1 ? 1 : v);
        rate = (t >= T[0] && t <= T[n - 1]) ? 1 / dT : 0;
        blend = ee->blend_order == QRM_REF_NONIC ? NONIC : QUINTIC;
        nb = ee->blend_order == QRM_REF_NONIC ? 10 : 6;
        for (k = 0; k < 5; ++k) S[k] = poly_derivative(blend, nb, k, v);
        for (k = 1; k < 5; ++k)                  /* chain rule, as scale[k:] *= rate */
            for (i = k; i < 5; ++i) S[i] *= rate;
        for (k = 0; k < 5; ++k)
            for (j = 0; j < 3; ++j) out->ee[k][j] = (P[3 * (seg + 1) + j] - P[3 * seg + j]) * S[k];
        for (j = 0; j < 3; ++j) out->ee[0][j] += P[3 * seg + j];
    }
    for (j = 0; j < QRM_CTRL_NR; ++j)
        for (k = 0; k < 5; ++k) out->shape[k][j] = poly_derivative(shape[j].coef, shape[j].n_coef, k, t);
    return 0;
}
