/* ---------------------------------------------------------------------------
 * Time loop of the compiled closed loop (template: templates/closed_loop/driver.c,
 * rendered by runtime/closed_loop.py; do not edit the rendered copy).
 * ${step}: one integrator step, CasADi-generated above this line.
 * ------------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>

/* Run n steps from x (overwritten with the last state).  Step k reads the
 * reference and disturbance rows k*${rows}..k*${rows}+${rows} and writes log row k
 * (the signals at the step's start).  Returns the number of log rows written:
 * n, or k+1 if the state became non-finite in step k, or -1 on allocation failure. */
long long ${step}_run(long long n, double *x, const double *ref, const double *dist, double h,
                      const double *pp, const double *pc, double *log)
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w, i;
    long long k;
    ${step}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real **arg = malloc(sizeof(casadi_real *) * (sz_arg > 6 ? sz_arg : 6));
    casadi_real **res = malloc(sizeof(casadi_real *) * (sz_res > 2 ? sz_res : 2));
    casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
    casadi_real *w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
    double xn[${nx}];
    if (!arg || !res || !iw || !w) { free(arg); free(res); free(iw); free(w); return -1; }
    for (k = 0; k < n; ++k) {
        int finite = 1;
        arg[0] = x;
        arg[1] = ref + k * ${rows} * ${ndref};
        arg[2] = dist + k * ${rows} * ${ndist};
        arg[3] = &h;
        arg[4] = pp;
        arg[5] = pc;
        res[0] = xn;
        res[1] = log + k * ${nlog};
        ${step}(arg, res, iw, w, 0);
        for (i = 0; i < ${nx}; ++i) finite &= (xn[i] - xn[i] == 0.0);
        if (!finite) { free(arg); free(res); free(iw); free(w); return k + 1; }
        memcpy(x, xn, sizeof xn);
    }
    free(arg); free(res); free(iw); free(w);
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
