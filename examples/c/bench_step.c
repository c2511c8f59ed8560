/* The controller step alone (qrm_controller_step: Algorithm 1, the law, the observer's
 * Euler update), one call at a time, warm, at mission 1's initial state.
 *   bench_step [CALLS]   prints "ns_per_call <value>" (the best of 5 runs of CALLS calls). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "qrm_controller.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static qrm_controller_state st;
    qrm_controller_params prm;
    qrm_controller_output out;
    qrm_reference_sample ref;
    qrm_real q[QRM_CTRL_NQ], qd[QRM_CTRL_NQ];
    long calls = argc > 1 ? atol(argv[1]) : 200000, i;
    double best = 1e30, sink = 0;
    int r, j;

    memset(&ref, 0, sizeof ref);
    memset(q, 0, sizeof q);
    memset(qd, 0, sizeof qd);
    ref.ee[0][0] = 5; ref.ee[0][1] = 6; ref.ee[0][2] = 1;
    ref.shape[1][1] = 1;
    q[2] = (qrm_real)0.8; q[3] = (qrm_real)0.314; q[4] = (qrm_real)0.286; q[6] = (qrm_real)0.785;
    qrm_controller_default_params(&prm);
    if (qrm_controller_init(&st, &prm, 0, q, qd, &ref) != QRM_CTRL_OK) return 1;
    for (r = 0; r < 5; ++r) {
        double t0 = now();
        for (i = 0; i < calls; ++i) {
            qd[0] = (qrm_real)(1e-9 * (double)(i & 7));   /* an input that changes */
            if (qrm_controller_step(&st, 0, q, qd, &ref, (qrm_real)1e-9, &out) != QRM_CTRL_OK) return 1;
            sink += (double)out.thrust;
        }
        t0 = (now() - t0) / (double)calls * 1e9;
        if (t0 < best) best = t0;
    }
    for (j = 0; j < 3; ++j) sink += (double)out.tau_hat[j];
    printf("ns_per_call %.1f\nstate_bytes %lu\n", best, (unsigned long)sizeof st);
    return sink != sink;   /* keeps the calls */
}
