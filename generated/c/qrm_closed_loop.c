/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_closed_loop.c.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* Time loop of the compiled closed loop for model "paper" (nq = 8).
 *
 * runtime/simulation/ generates the integrator step, the closed-loop vector field and
 * Algorithm 1's reference rows with CasADi (loop.py, integrators.py); its driver.py defines
 *   QRM_CL_STEP, QRM_CL_RHS, QRM_CL_ALG   the three CasADi function names,
 *   QRM_CL_ROWS                           signal rows per step beyond the first (2 substeps),
 *   QRM_CL_NREF, QRM_CL_NDREF, QRM_CL_NLOG  reference, derived-reference and log widths,
 *   QRM_CL_NX, QRM_CL_NDIST               (only with plant options) state and disturbance-row widths,
 * and compiles that code followed by this file.  Re-entrant: no mutable static data;
 * every work array is the caller's stack or allocated per call.
 */
#include <stdlib.h>
#include <string.h>

/* The state and disturbance-row widths of the paper's plant; the plant options of
 * runtime/plant/options.py (rotor speeds in the state, wind in the disturbance row) define
 * their own before this file. */
#ifndef QRM_CL_NX
#define QRM_CL_NX 19        /* plant state (2 nq) and observer state (3) */
#endif
#ifndef QRM_CL_NDIST
#define QRM_CL_NDIST 19     /* tau_dL (3), noise on q (nq), noise on q' (nq) */
#endif
#define QRM_CL_CAT_(a, b) a##b
#define QRM_CL_CAT(a, b) QRM_CL_CAT_(a, b)

/* The work arrays a CasADi function needs, allocated together (NULL on failure). */
typedef struct {
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
} qrm_cl_work;

static int qrm_cl_work_alloc(qrm_cl_work *wk, casadi_int sz_arg, casadi_int sz_res, casadi_int sz_iw,
                             casadi_int sz_w, casadi_int min_arg, casadi_int min_res)
{
    wk->arg = malloc(sizeof(casadi_real *) * (sz_arg > min_arg ? sz_arg : min_arg));
    wk->res = malloc(sizeof(casadi_real *) * (sz_res > min_res ? sz_res : min_res));
    wk->iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
    wk->w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
    return wk->arg && wk->res && wk->iw && wk->w;
}

static void qrm_cl_work_free(qrm_cl_work *wk)
{
    free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
}

/* Run n steps from x (overwritten with the last state).  Step k reads the reference
 * rows k*ROWS..k*ROWS+ROWS and the disturbance rows of the same indices, and writes log
 * row k (the signals at the step's start).  A disturbance row has dist_width values
 * (3: tau_dL only, the noise columns are zero; or QRM_CL_NDIST) and rows are dist_stride
 * doubles apart (0: one constant row).  Log entry (k, j) is at log[k * log_rs + j * log_cs]
 * (row-major: log_rs = NLOG, log_cs = 1; the caller's column-major log keeps each signal
 * contiguous).  Returns the number of log rows written: n, or k+1 if the state became
 * non-finite in step k, or -1 on allocation failure or a bad dist_width. */
long long qrm_cl_run(long long n, double *x, const double *ref, const double *dist,
                     long long dist_stride, long long dist_width, double h,
                     const double *pp, const double *pc, double *log,
                     long long log_rs, long long log_cs)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w, i;
    long long k, j;
    double xn[QRM_CL_NX];
    double dbuf[(QRM_CL_ROWS + 1) * QRM_CL_NDIST];
    /* a strided log is written in blocks of LOG_BLOCK rows: row-major here, then one
     * contiguous run per signal (scattering each row over NLOG pages was ~20 % slower,
     * 32-row blocks ~5 %, 128-row blocks ~1 %) */
    enum { LOG_BLOCK = 128 };
    double *lbuf = NULL;
    long long k0 = 0;
    qrm_cl_work wk;
    const int log_direct = log_rs == QRM_CL_NLOG && log_cs == 1;
    /* direct: the step reads the caller's rows; otherwise they are widened into dbuf */
    const int direct = dist_width == QRM_CL_NDIST && dist_stride == QRM_CL_NDIST;
    if (dist_width != 3 && dist_width != QRM_CL_NDIST) return -1;
    QRM_CL_CAT(QRM_CL_STEP, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (!log_direct) lbuf = malloc(sizeof(double) * LOG_BLOCK * QRM_CL_NLOG);
    if (!qrm_cl_work_alloc(&wk, sz_arg, sz_res, sz_iw, sz_w, 6, 2) || (!log_direct && !lbuf)) {
        qrm_cl_work_free(&wk); free(lbuf); return -1;
    }
    memset(dbuf, 0, sizeof dbuf);
    if (!direct && dist_stride == 0)
        for (j = 0; j <= QRM_CL_ROWS; ++j) memcpy(dbuf + j * QRM_CL_NDIST, dist, sizeof(double) * dist_width);
    for (k = 0; k < n; ++k) {
        int finite = 1;
        if (direct) {
            wk.arg[2] = dist + k * QRM_CL_ROWS * QRM_CL_NDIST;
        } else {
            if (dist_stride != 0)
                for (j = 0; j <= QRM_CL_ROWS; ++j)
                    memcpy(dbuf + j * QRM_CL_NDIST, dist + (k * QRM_CL_ROWS + j) * dist_stride,
                           sizeof(double) * dist_width);
            wk.arg[2] = dbuf;
        }
        wk.arg[0] = x;
        wk.arg[1] = ref + k * QRM_CL_ROWS * QRM_CL_NDREF;
        wk.arg[3] = &h;
        wk.arg[4] = pp;
        wk.arg[5] = pc;
        wk.res[0] = xn;
        wk.res[1] = log_direct ? log + k * QRM_CL_NLOG : lbuf + (k - k0) * QRM_CL_NLOG;
        QRM_CL_STEP(wk.arg, wk.res, wk.iw, wk.w, 0);
        for (i = 0; i < QRM_CL_NX; ++i) finite &= (xn[i] - xn[i] == 0.0);
        if (!log_direct && (!finite || k + 1 == n || k + 1 - k0 == LOG_BLOCK)) {
            for (i = 0; i < QRM_CL_NLOG; ++i)
                for (j = k0; j <= k; ++j) log[j * log_rs + i * log_cs] = lbuf[(j - k0) * QRM_CL_NLOG + i];
            k0 = k + 1;
        }
        if (!finite) { qrm_cl_work_free(&wk); free(lbuf); return k + 1; }
        memcpy(x, xn, sizeof xn);
    }
    qrm_cl_work_free(&wk); free(lbuf);
    return n;
}

/* Algorithm 1 on n reference rows (NREF columns) -> derived rows (NDREF): it depends
 * on the reference only, so it runs once per row here, not in every RK4 stage.
 * Returns 0, a CasADi error flag, or -1 on allocation failure. */
int qrm_cl_alg_rows(long long n, const double *ref, const double *pc, double *out)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    qrm_cl_work wk;
    long long k;
    int flag = 0;
    QRM_CL_CAT(QRM_CL_ALG, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (!qrm_cl_work_alloc(&wk, sz_arg, sz_res, sz_iw, sz_w, 2, 1)) { qrm_cl_work_free(&wk); return -1; }
    for (k = 0; k < n; ++k) {
        wk.arg[0] = ref + k * QRM_CL_NREF;
        wk.arg[1] = pc;
        wk.res[0] = out + k * QRM_CL_NDREF;
        flag |= QRM_CL_ALG(wk.arg, wk.res, wk.iw, wk.w, 0);
    }
    qrm_cl_work_free(&wk);
    return flag;
}

/* The closed-loop vector field at one point (for the tight-tolerance reference).
 * Returns 0, a CasADi error flag, or -1 on allocation failure. */
int qrm_cl_rhs_eval(const double *x, const double *ref, const double *dist,
                    const double *pp, const double *pc, double *xdot)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    qrm_cl_work wk;
    int flag;
    QRM_CL_CAT(QRM_CL_RHS, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (!qrm_cl_work_alloc(&wk, sz_arg, sz_res, sz_iw, sz_w, 5, 1)) { qrm_cl_work_free(&wk); return -1; }
    wk.arg[0] = x; wk.arg[1] = ref; wk.arg[2] = dist; wk.arg[3] = pp; wk.arg[4] = pc;
    wk.res[0] = xdot;
    flag = QRM_CL_RHS(wk.arg, wk.res, wk.iw, wk.w, 0);
    qrm_cl_work_free(&wk);
    return flag;
}
