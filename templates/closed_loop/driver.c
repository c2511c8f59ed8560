/* ---------------------------------------------------------------------------
 * Time loop of the compiled closed loop (template: templates/closed_loop/driver.c,
 * rendered by runtime/closed_loop.py; do not edit the rendered copy).
 * ${step}: one integrator step, CasADi-generated above this line.
 * ------------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>

/* Run n steps from x (overwritten with the last state).  Step k reads the
 * reference rows k*${rows}..k*${rows}+${rows} and the disturbance rows of the same
 * indices, and writes log row k (the signals at the step's start).  A disturbance row
 * has dist_width values (3: tau_dL only, the noise columns are zero; or ${ndist}) and rows
 * are dist_stride doubles apart (0: one constant row).  Log entry (k, j) is at
 * log[k * log_rs + j * log_cs] (row-major: log_rs = ${nlog}, log_cs = 1; the caller's
 * column-major log keeps each signal contiguous).  Returns the number of log rows
 * written: n, or k+1 if the state became non-finite in step k, or -1 on allocation
 * failure or a bad dist_width. */
long long ${step}_run(long long n, double *x, const double *ref, const double *dist,
                      long long dist_stride, long long dist_width, double h,
                      const double *pp, const double *pc, double *log,
                      long long log_rs, long long log_cs)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w, i;
    long long k, j;
    double xn[${nx}];
    double dbuf[(${rows} + 1) * ${ndist}];
    /* a strided log is written in blocks of LOG_BLOCK rows: row-major here, then one
     * contiguous run per signal (scattering each row over ${nlog} pages was ~20 % slower,
     * 32-row blocks ~5 %, 128-row blocks ~1 %) */
    enum { LOG_BLOCK = 128 };
    double *lbuf = NULL;
    long long k0 = 0;
    const int log_direct = log_rs == ${nlog} && log_cs == 1;
    /* direct: the step reads the caller's rows; otherwise they are widened into dbuf */
    const int direct = dist_width == ${ndist} && dist_stride == ${ndist};
    if (dist_width != 3 && dist_width != ${ndist}) return -1;
    ${step}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real **arg = malloc(sizeof(casadi_real *) * (sz_arg > 6 ? sz_arg : 6));
    casadi_real **res = malloc(sizeof(casadi_real *) * (sz_res > 2 ? sz_res : 2));
    casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
    casadi_real *w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
    if (!log_direct) lbuf = malloc(sizeof(double) * LOG_BLOCK * ${nlog});
    if (!arg || !res || !iw || !w || (!log_direct && !lbuf)) {
        free(arg); free(res); free(iw); free(w); free(lbuf); return -1;
    }
    memset(dbuf, 0, sizeof dbuf);
    if (!direct && dist_stride == 0)
        for (j = 0; j <= ${rows}; ++j) memcpy(dbuf + j * ${ndist}, dist, sizeof(double) * dist_width);
    for (k = 0; k < n; ++k) {
        int finite = 1;
        if (direct) {
            arg[2] = dist + k * ${rows} * ${ndist};
        } else {
            if (dist_stride != 0)
                for (j = 0; j <= ${rows}; ++j)
                    memcpy(dbuf + j * ${ndist}, dist + (k * ${rows} + j) * dist_stride,
                           sizeof(double) * dist_width);
            arg[2] = dbuf;
        }
        arg[0] = x;
        arg[1] = ref + k * ${rows} * ${ndref};
        arg[3] = &h;
        arg[4] = pp;
        arg[5] = pc;
        res[0] = xn;
        res[1] = log_direct ? log + k * ${nlog} : lbuf + (k - k0) * ${nlog};
        ${step}(arg, res, iw, w, 0);
        for (i = 0; i < ${nx}; ++i) finite &= (xn[i] - xn[i] == 0.0);
        if (!log_direct && (!finite || k + 1 == n || k + 1 - k0 == LOG_BLOCK)) {
            for (i = 0; i < ${nlog}; ++i)
                for (j = k0; j <= k; ++j) log[j * log_rs + i * log_cs] = lbuf[(j - k0) * ${nlog} + i];
            k0 = k + 1;
        }
        if (!finite) { free(arg); free(res); free(iw); free(w); free(lbuf); return k + 1; }
        memcpy(x, xn, sizeof xn);
    }
    free(arg); free(res); free(iw); free(w); free(lbuf);
    return n;
}

/* Algorithm 1 on n reference rows (${nref} columns) -> derived rows (${ndref}): it depends
 * on the reference only, so it runs once per row here, not in every RK4 stage. */
int ${alg}_rows(long long n, const double *ref, const double *pc, double *out)
{
    static casadi_real w[${alg_w}];
    static casadi_int iw[${alg_iw}];
    const casadi_real *arg[${alg_arg}];
    casadi_real *res[${alg_res}];
    long long k;
    int flag = 0;
    for (k = 0; k < n; ++k) {
        arg[0] = ref + k * ${nref};
        arg[1] = pc;
        res[0] = out + k * ${ndref};
        flag |= ${alg}(arg, res, iw, w, 0);
    }
    return flag;
}

/* The closed-loop vector field at one point (for the tight-tolerance reference). */
int ${rhs}_eval(const double *x, const double *ref, const double *dist,
                const double *pp, const double *pc, double *xdot)
{
    static casadi_real w[${rhs_w}];
    static casadi_int iw[${rhs_iw}];
    const casadi_real *arg[${rhs_arg}] = {x, ref, dist, pp, pc};
    casadi_real *res[${rhs_res}] = {xdot};
    return ${rhs}(arg, res, iw, w, 0);
}
