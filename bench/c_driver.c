/* Times the generated C of one model (qrm_model.c of any generated set, compiled with
 * -I <its c/ directory>) in a C loop over 512 random states: no Python in the loop.
 * Sized by QRM_NQ.  "mass_matrix+bias" is the two kernels called one after the other,
 * "mass_matrix_and_bias" the one kernel computing both.  argv: [ms per repetition (20)] [repetitions (7)].  Prints
 * "<name> <ns per call>" lines, each the best of the repetitions. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "qrm_model.h"

#define NS 512

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double q[NS][QRM_NQ], qd[NS][QRM_NQ], tau[NS][QRM_NQ];
static volatile double sink;

/* A warm-up pass over the states calibrates the iterations to ~ms per repetition. */
#define TIME(label, call)                                                   \
    do {                                                                    \
        double best = 1e30, acc = 0.0, t0 = now(), pass;                    \
        int rep, r, i, iters;                                               \
        for (i = 0; i < NS; ++i) {                                          \
            call;                                                           \
            acc += out[1];                                                  \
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
                    acc += out[1];                                          \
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
    double p[QRM_NP], out[QRM_NQ * QRM_NQ], out2[QRM_NQ];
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
    TIME("mass_matrix", qrm_mass_matrix(q[i], p, out));
    TIME("bias", qrm_bias(q[i], qd[i], p, out));
    TIME("mass_matrix+bias", (qrm_mass_matrix(q[i], p, out), qrm_bias(q[i], qd[i], p, out2)));
    TIME("mass_matrix_and_bias", qrm_mass_matrix_and_bias(q[i], qd[i], p, out, out2));
    TIME("forward_dynamics", qrm_forward_dynamics(q[i], qd[i], tau[i], p, out));
    return 0;
}
