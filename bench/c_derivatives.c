/* Times the generated derivative kernels of one model (qrm_model.c of a generated set that has
 * them, compiled with -I <its c/ directory> and the flags of bench/c_driver.c) in a C loop over
 * 512 random states (the ranges of bench/c_driver.c; qdd drawn as tau is): no Python in the
 * loop.  forward_dynamics is timed in the same binary, so each derivative's cost in
 * forward_dynamics calls is a same-run ratio.  Sized by QRM_NQ.  argv: [ms per repetition (20)]
 * [repetitions (7)].  Prints "<name> <ns per call>" lines, each the best of the repetitions. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "qrm_model.h"

#define NS 512
#define NN (QRM_NQ * QRM_NQ)

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double q[NS][QRM_NQ], qd[NS][QRM_NQ], tau[NS][QRM_NQ];
static double A[NN], B[NN], C[NN], v[QRM_NQ];
static volatile double sink;

/* A warm-up pass over the states calibrates the iterations to ~ms per repetition; every
 * output is read after each call (so none is dead code). */
#define TIME(label, call)                                                   \
    do {                                                                    \
        double best = 1e30, acc = 0.0, t0 = now(), pass;                    \
        int rep, r, i, iters;                                               \
        for (i = 0; i < NS; ++i) {                                          \
            call;                                                           \
            acc += A[1] + B[1] + C[1] + v[1];                               \
        }                                                                   \
        pass = now() - t0;                                                  \
        iters = (int)ceil(ms * 1e-3 / (pass > 1e-9 ? pass : 1e-9));         \
        if (iters < 1)                                                      \
            iters = 1;                                                      \
        for (rep = 0; rep < reps; ++rep) {                                  \
            t0 = now();                                                     \
            for (r = 0; r < iters; ++r)                                     \
                for (i = 0; i < NS; ++i) {                                  \
                    call;                                                   \
                    acc += A[1] + B[1] + C[1] + v[1];                       \
                }                                                           \
            t0 = (now() - t0) / ((double)iters * NS) * 1e9;                 \
            if (t0 < best)                                                  \
                best = t0;                                                  \
        }                                                                   \
        sink = acc;                                                         \
        printf("%s %.2f\n", label, best);                                   \
    } while (0)

int main(int argc, char **argv)
{
    double p[QRM_NP];
    double ms = argc > 1 ? atof(argv[1]) : 20.0;
    int reps = argc > 2 ? atoi(argv[2]) : 7, i, j;
    srand(12345);
    for (i = 0; i < NS; ++i)
        for (j = 0; j < QRM_NQ; ++j) {
            q[i][j] = 6.0 * rand() / RAND_MAX - 3.0;
            qd[i][j] = 2.0 * rand() / RAND_MAX - 1.0;
            tau[i][j] = 10.0 * rand() / RAND_MAX - 5.0;
        }
    qrm_default_params(p);
    TIME("forward_dynamics", qrm_forward_dynamics(q[i], qd[i], tau[i], p, v));
    TIME("forward_dynamics_derivatives", qrm_forward_dynamics_derivatives(q[i], qd[i], tau[i], p, A, B, C, v));
    TIME("inverse_dynamics", qrm_inverse_dynamics(q[i], qd[i], tau[i], p, v));
    TIME("inverse_dynamics_derivatives", qrm_inverse_dynamics_derivatives(q[i], qd[i], tau[i], p, A, B));
    return 0;
}
