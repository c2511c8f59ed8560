/* Times the generated C (generated/c/qrm_model.c) in a C loop over random states:
 * no Python in the loop.  Prints "<name> <ns per call>" lines (best of REPS). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "qrm_model.h"

#define NS 512
#define REPS 7

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double q[NS][8], qd[NS][8], tau[NS][8];
static volatile double sink;

#define TIME(label, call)                                                   \
    do {                                                                    \
        double best = 1e30;                                                 \
        int rep, r, i;                                                      \
        for (rep = 0; rep < REPS; ++rep) {                                  \
            double t0 = now(), acc = 0.0;                                   \
            for (r = 0; r < iters; ++r)                                     \
                for (i = 0; i < NS; ++i) {                                  \
                    call;                                                   \
                    acc += out[1];                                          \
                }                                                           \
            t0 = (now() - t0) / ((double)iters * NS) * 1e9;                 \
            sink = acc;                                                     \
            if (t0 < best)                                                  \
                best = t0;                                                  \
        }                                                                   \
        printf("%s %.2f\n", label, best);                                   \
    } while (0)

int main(int argc, char **argv)
{
    double p[QRM_NP], out[64], out2[8];
    int iters = argc > 1 ? atoi(argv[1]) : 200, i, j;
    srand(12345);
    for (i = 0; i < NS; ++i)
        for (j = 0; j < 8; ++j) {
            q[i][j] = 6.0 * rand() / RAND_MAX - 3.0;
            qd[i][j] = 2.0 * rand() / RAND_MAX - 1.0;
            tau[i][j] = 10.0 * rand() / RAND_MAX - 5.0;
        }
    qrm_default_params(p);
    TIME("mass_matrix", qrm_mass_matrix(q[i], p, out));
    TIME("bias", qrm_bias(q[i], qd[i], p, out));
    TIME("mass_matrix+bias", (qrm_mass_matrix(q[i], p, out), qrm_bias(q[i], qd[i], p, out2)));
    TIME("forward_dynamics", qrm_forward_dynamics(q[i], qd[i], tau[i], p, out));
    return 0;
}
