/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_model.c.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* Generated from the trig-polynomial derivation (derive/): each function is one
 * joint CSE over its outputs; sin/cos of each angle are computed once, together. */
#include <math.h>
#include <stddef.h>

#include "qrm_model.h"

/* s[i] = sin(x[i]), c[i] = cos(x[i]), i < n (n <= QRM_NS: the angles are shape
 * coordinates), a kernel's angles at once.  With FMA (the runtime's -march=native): inline
 * and written branch-free over the angles so that the compiler vectorizes it (4 lanes and
 * a scalar one for a 5th angle) -- the libm calls and the spills around them were a third
 * of forward_dynamics.  k = round(x 2/pi) by the 1.5 2^52 shifter (m's low bits are k's:
 * no conversion to an integer).  x - k pi/2 = y - nyt by Cody-Waite with FMA, pi/2 = P1
 * (53 bits) + P2 (33 bits) + P3: r = x - k P1 is exact (|k| < 2^20, |x - k P1| < 1, so 53
 * bits from its top down to 2^-53 <= ulp(x)), p = k P2 is exact, and y = r - p rounded has
 * its error exact (Fast2Sum: r is a multiple of 2^-53 >= ulp(p)): good to ~120 bits for
 * |x| < 1e6.  The kernels wait for these (latency), so the polynomials start from the
 * exact r, one step before y: z = r (r - 2p) = (x - k pi/2)^2 to ~2^-52 (k P3 and the
 * square of the tail are far below), and the tail's first-order terms are z's own (sin's
 * y^3 = z y) or -r p inside cos' exact -r^2/2.  fdlibm's (musl's) __kernel_sin/__kernel_cos
 * coefficients on [-pi/4, pi/4] split for depth, sin = y - (y^3 zz S_hi(z) + (y^3 S_lo(z)
 * + nyt)) (nyt = -tail is +0 at x = +-0: sin(-0) = -0) and cos = 1 + (-r^2/2 + (zz^2
 * C_hi(z) + (zz C_lo(z) + r p))) with r^2/2 exact inside the FMA, so that each sum
 * (< 0.3) is rounded once: error < 0.82 ulp (measured on 3e6 angles;
 * tests/test_codegen_fd.py).  Quadrant k mod 4 by sign bits: k odd swaps sin and cos and
 * negates cos, bit 1 of k negates both.  |x| >= 1e6, inf and NaN go to libm
 * after the loop (one test of the lanes' OR; the fast path meanwhile computes harmless
 * junk).  Without FMA libm's own dispatch is the faster; -ffast-math would reassociate the
 * reduction's exact parts, so it gets libm too. */
#if defined(__FMA__) && !defined(__FAST_MATH__)
#include <stdint.h>
#include <string.h>
static inline void qrm__sincos(int n, const double *restrict x, double *restrict s, double *restrict c)
{
    uint64_t big = 0;
    int i;
    for (i = 0; i < n; ++i) {
        const double xi = x[i];
        const double m = fma(xi, 6.36619772367581382433e-01, 0x1.8p52);  /* k = round(x 2/pi) */
        const double kd = m - 0x1.8p52;
        const double r = fma(-kd, 0x1.921fb54442d18p+0, xi);               /* x - k P1: exact */
        const double p = kd * 0x1.1a626331p-54;                            /* k P2: exact */
        const double y = r - p;
        const double nyt = fma(kd, 0x1.1a626331p-54, y - r) + kd * 0x1.1701b839a252p-88;  /* x - k pi/2 = y - nyt */
        const double z = r * fma(p, -2.0, r), zz = z * z, z4 = zz * zz, v = z * y, hr = 0.5 * r;
        const double sbc = (1.98412698298579493134e-04 + z * -2.75573137070700676789e-06)
                          + zz * (2.50507602534068634195e-08 + z * -1.58969099521155010221e-10);
        const double cbc = (2.48015872894767294178e-05 + z * -2.75573143513906633035e-07)
                          + zz * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11);
        const double sy = y - fma(v * zz, sbc, fma(v, 1.66666666666666324348e-01 + z * -8.33333333332248946124e-03, nyt));
        const double qc = fma(z4, cbc, fma(zz, 4.16666666666666019037e-02 + z * -1.38888888888741095749e-03, r * p));
        const double cy = 1.0 + fma(-hr, r, qc);                           /* r^2/2 exact */
        uint64_t q, ax, a, b;
        double sa, cb;
        memcpy(&q, &m, sizeof q);                                          /* low bits: k */
        memcpy(&ax, &xi, sizeof ax);
        big |= 0x412e848000000000ull - (ax & 0x7fffffffffffffffull) - 1;  /* sign bit: |x| >= 1e6 */
        sa = (q & 1) ? cy : sy;                                            /* k odd: swap */
        cb = (q & 1) ? sy : cy;
        memcpy(&a, &sa, sizeof a);
        memcpy(&b, &cb, sizeof b);
        a ^= (q << 62) & 0x8000000000000000ull;                            /* bit 1: negate both, */
        b ^= ((q << 62) ^ (q << 63)) & 0x8000000000000000ull;              /* bit 0: cos too */
        memcpy(&s[i], &a, sizeof a);
        memcpy(&c[i], &b, sizeof b);
    }
    if (big >> 63)
        for (i = 0; i < n; ++i)
            if (!(fabs(x[i]) < 1.0e6)) {
                s[i] = sin(x[i]);
                c[i] = cos(x[i]);
            }
}
#else
static inline void qrm__sincos(int n, const double *restrict x, double *restrict s, double *restrict c)
{
    int i;
    for (i = 0; i < n; ++i) {
        s[i] = sin(x[i]);
        c[i] = cos(x[i]);
    }
}
#endif

int qrm_param_count(void)
{
    return QRM_NP;
}

const char *qrm_param_name(int i)
{
    static const char *const names[QRM_NP] = {
        "m0",
        "m1",
        "I0xx",
        "I0yy",
        "I0zz",
        "I0xy",
        "I0xz",
        "I0yz",
        "I1xx",
        "I1yy",
        "I1zz",
        "I1xy",
        "I1xz",
        "I1yz",
        "l",
        "g",
    };
    return (i >= 0 && i < QRM_NP) ? names[i] : NULL;
}

void qrm_default_params(double *p)
{
    p[0] = 5.0;  /* m0 */
    p[1] = 1.0;  /* m1 */
    p[2] = 0.2;  /* I0xx */
    p[3] = 0.2;  /* I0yy */
    p[4] = 0.2;  /* I0zz */
    p[5] = 0.0;  /* I0xy */
    p[6] = 0.0;  /* I0xz */
    p[7] = 0.0;  /* I0yz */
    p[8] = 0.002;  /* I1xx */
    p[9] = 0.002;  /* I1yy */
    p[10] = 0.002;  /* I1zz */
    p[11] = 0.0;  /* I1xy */
    p[12] = 0.0;  /* I1xz */
    p[13] = 0.0;  /* I1yz */
    p[14] = 0.5;  /* l */
    p[15] = 9.81;  /* g */
}

/* M(q), eq. (9): the Hessian of the kinetic energy in q'.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M[64]: 8x8 row-major (output)
 */
void qrm_mass_matrix(const double *q, const double *p, double *M)
{
    /* 250 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    M[1] = 0;
    M[8] = M[1];
    M[2] = 0;
    M[16] = M[2];
    M[10] = 0;
    M[17] = M[10];
    M[21] = 0;
    M[42] = M[21];
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double t0 = ((1.0/2.0))*l;
    const double k_r1_0 = -k_Q1_02*t0;
    const double k_r1_1 = -k_Q1_12*t0;
    const double k_r1_2 = -k_Q1_22*t0;
    const double t1 = I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02;
    const double t2 = I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02;
    const double t3 = I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02;
    const double k_Ib1_00 = k_Q1_00*t1 + k_Q1_01*t2 + k_Q1_02*t3;
    const double k_Ib1_01 = k_Q1_10*t1 + k_Q1_11*t2 + k_Q1_12*t3;
    const double k_Ib1_02 = k_Q1_20*t1 + k_Q1_22*t3;
    const double t4 = I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12;
    const double t5 = I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12;
    const double k_Ib1_11 = k_Q1_10*t4 + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*t5;
    const double k_Ib1_12 = k_Q1_20*t4 + k_Q1_22*t5;
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t6 = m0 + m1;
    M[0] = t6;
    M[9] = t6;
    M[18] = t6;
    const double t7 = k_r1_0*m1;
    const double t8 = k_r1_2*m1;
    const double t9 = c_phi_p*c_phi_r;
    const double t10 = k_r1_1*m1;
    const double t11 = c_phi_p*s_phi_r;
    M[22] = s_phi_p*t10 + t11*t7;
    M[50] = M[22];
    const double t12 = -s_phi_p*t7 + t10*t11 + t8*t9;
    M[4] = c_phi_y*t12;
    M[32] = M[4];
    const double t13 = c_phi_p*s_phi_y;
    const double t14 = c_phi_r*c_phi_y;
    const double t15 = s_phi_r*s_phi_y;
    const double t16 = s_phi_p*t15 + t14;
    M[14] = k_r1_0*m1*t16 - t10*t13;
    M[49] = M[14];
    const double t17 = c_phi_r*s_phi_y;
    const double t18 = -c_phi_y*s_phi_r + s_phi_p*t17;
    const double t19 = t10*t16 + t13*t7 + t18*t8;
    const double t20 = -t19;
    M[3] = -s_phi_p*t20 + t12*t13;
    M[24] = M[3];
    M[5] = t20;
    M[40] = M[5];
    const double t21 = c_phi_p*c_phi_y;
    const double t22 = c_phi_y*s_phi_p*s_phi_r - t17;
    M[6] = k_r1_0*m1*t22 - t10*t21;
    M[48] = M[6];
    const double t23 = k_z1_1*t8;
    const double t24 = k_z1_0*t8;
    const double t25 = s_phi_p*t14 + t15;
    const double t26 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    M[23] = c_phi_p*c_phi_r*m1*t26 - s_phi_p*t23 - t11*t24;
    M[58] = M[23];
    const double t27 = m1*t26;
    M[7] = t21*t23 - t22*t24 + t25*t27;
    M[56] = M[7];
    M[15] = t13*t23 - t16*t24 + t18*t27;
    M[57] = M[15];
    const double t28 = -t12;
    M[12] = -s_phi_y*t28;
    M[33] = M[12];
    const double t29 = t10*t22 + t21*t7 + t25*t8;
    M[11] = -s_phi_p*t29 + t21*t28;
    M[25] = M[11];
    M[13] = t29;
    M[41] = M[13];
    const double t30 = -t29;
    M[19] = t13*t30 + t19*t21;
    M[26] = M[19];
    M[20] = c_phi_y*t30 - s_phi_y*t19;
    M[34] = M[20];
    const double t31 = (k_r1_1*k_r1_1)*m1;
    const double t32 = (k_r1_2*k_r1_2)*m1;
    const double t33 = k_Ib1_00 + t31 + t32;
    const double t34 = I0xx + t33;
    M[27] = t34;
    const double t35 = k_Ib1_01 - k_r1_0*t10;
    const double t36 = I0xy + t35;
    const double t37 = k_Ib1_02 - k_r1_0*t8;
    M[30] = t37;
    M[51] = M[30];
    const double t38 = I0xz + t37;
    const double t39 = c_phi_r*t36 - s_phi_r*t38;
    M[28] = t39;
    M[35] = M[28];
    const double t40 = -s_phi_p*t34 + t11*t36 + t38*t9;
    M[29] = t40;
    M[43] = M[29];
    const double t41 = k_z1_0*t33 + k_z1_1*t35;
    M[31] = t41;
    M[59] = M[31];
    const double t42 = k_Ib1_12 - k_r1_2*t10;
    const double t43 = I0yz + t42;
    const double t44 = s_phi_r*t43;
    const double t45 = (k_r1_0*k_r1_0)*m1;
    const double t46 = k_Ib1_11 + t32 + t45;
    const double t47 = I0yy + t46;
    const double t48 = c_phi_r*t47 - t44;
    const double t49 = c_phi_r*t43;
    const double t50 = k_Ib1_22 + t31 + t45;
    M[38] = c_phi_r*t42 - s_phi_r*t50;
    M[52] = M[38];
    M[46] = -s_phi_p*t37 + t11*t42 + t50*t9;
    M[53] = M[46];
    M[54] = t50;
    const double t51 = I0zz + t50;
    M[45] = -s_phi_p*t40 + t11*(c_phi_p*t49 - s_phi_p*t36 + t11*t47) + t9*(c_phi_p*t44 - s_phi_p*t38 + t51*t9);
    const double t52 = -s_phi_r*t51 + t49;
    M[36] = c_phi_r*t48 - s_phi_r*t52;
    M[37] = -s_phi_p*t39 + t11*t48 + t52*t9;
    M[44] = M[37];
    const double t53 = k_z1_0*t37 + k_z1_1*t42;
    M[55] = t53;
    M[62] = M[55];
    const double t54 = k_z1_0*t35 + k_z1_1*t46;
    M[39] = c_phi_r*t54 - s_phi_r*t53;
    M[60] = M[39];
    M[47] = -s_phi_p*t41 + t11*t54 + t53*t9;
    M[61] = M[47];
    M[63] = k_z1_0*t41 + k_z1_1*t54;
}

/* C(q, q') of eq. (9), from the Christoffel symbols of M.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   C[64]: 8x8 row-major (output)
 */
void qrm_coriolis_matrix(const double *q, const double *qd, const double *p, double *C)
{
    /* 1577 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double qd0 = qd[0];
    const double qd1 = qd[1];
    const double qd2 = qd[2];
    const double qd3 = qd[3];
    const double qd4 = qd[4];
    const double qd5 = qd[5];
    const double qd6 = qd[6];
    const double qd7 = qd[7];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    C[0] = 0;
    C[1] = 0;
    C[2] = 0;
    C[8] = 0;
    C[9] = 0;
    C[10] = 0;
    C[16] = 0;
    C[17] = 0;
    C[18] = 0;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double k_Ib1_00 = k_Q1_00*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_01*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_02*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_01 = k_Q1_10*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_11*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_12*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_02 = k_Q1_20*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_22*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_11 = k_Q1_10*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_12 = k_Q1_20*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_22*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t0 = c_phi_r*s_phi_y;
    const double t1 = c_phi_y*s_phi_r;
    const double t2 = -s_phi_p*t1 + t0;
    const double t3 = k_r1_1*m1;
    const double t4 = s_phi_r*s_phi_y;
    const double t5 = c_phi_r*c_phi_y;
    const double t6 = s_phi_p*t5 + t4;
    const double t7 = k_r1_2*m1;
    const double t8 = t6*t7;
    const double t9 = -t2;
    const double t10 = k_r1_0*m1;
    const double t11 = t10*t9;
    const double t12 = c_phi_r*t10;
    const double t13 = c_phi_r*t3;
    const double t14 = s_phi_r*t7;
    const double t15 = t13 - t14;
    const double t16 = c_phi_p*c_phi_y*t15 - c_phi_r*t11 - t12*t2;
    const double t17 = ((1.0/2.0))*qd4;
    const double t18 = t16*t17;
    const double t19 = c_phi_r*t7;
    const double t20 = c_phi_p*t19;
    const double t21 = s_phi_r*t3;
    const double t22 = c_phi_p*t21;
    const double t23 = t20 + t22;
    const double t24 = c_phi_p*c_phi_y;
    const double t25 = c_phi_p*c_phi_r;
    const double t26 = t10*t25;
    const double t27 = c_phi_p*s_phi_r;
    const double t28 = s_phi_p*t7;
    const double t29 = t26 + t28;
    const double t30 = s_phi_p*t3;
    const double t31 = t10*t27;
    const double t32 = -t30 - t31;
    const double t33 = -t11*t27 + t2*t32 + t23*t24 - t26*t6 + t29*t6;
    const double t34 = ((1.0/2.0))*qd5;
    const double t35 = t33*t34;
    const double t36 = k_z1_0*t8;
    const double t37 = k_r1_0*k_z1_1;
    const double t38 = k_r1_1*k_z1_0 - t37;
    const double t39 = m1*t2*t38 - t36;
    const double t40 = ((1.0/2.0))*qd7;
    const double t41 = t39*t40;
    const double t42 = t10*t6;
    const double t43 = c_phi_p*t3;
    const double t44 = c_phi_p*t7;
    const double t45 = t1*t44;
    const double t46 = t43*t5 - t45;
    const double t47 = -c_phi_y*s_phi_r + s_phi_p*t0;
    const double t48 = -t47;
    const double t49 = s_phi_p*t4 + t5;
    const double t50 = -t49;
    const double t51 = t50*t7;
    const double t52 = t3*t48 - t51;
    const double t53 = m1*t38;
    const double t54 = t53*t9;
    const double t55 = -t36 - t54;
    const double t56 = t17*t46 + t34*t52 + t40*t55;
    C[3] = qd3*(t2*t3 - t8) + qd6*t42 + t18 + t35 + t41 + t56;
    C[24] = -t18 - t35 - t41 + t56;
    const double t57 = (c_phi_r*c_phi_r);
    const double t58 = t10*t24;
    const double t59 = (s_phi_r*s_phi_r);
    const double t60 = t19 + t21;
    const double t61 = c_phi_y*s_phi_p;
    const double t62 = ((1.0/2.0))*qd3;
    const double t63 = c_phi_p*t60;
    const double t64 = t10*t50;
    const double t65 = -s_phi_r*t64 - s_phi_y*t63 - t12*t48;
    const double t66 = c_phi_p*t10;
    const double t67 = t1*t66;
    const double t68 = t13*t6 + t21*t9 + t67;
    const double t69 = ((1.0/2.0))*qd6;
    const double t70 = c_phi_r*t53;
    const double t71 = -k_z1_0*t14 + t70;
    const double t72 = c_phi_p*c_phi_y*t71 - c_phi_r*k_z1_1*t8 - k_z1_1*t14*t9;
    const double t73 = c_phi_p*t29;
    const double t74 = s_phi_p*t13 - s_phi_p*t14;
    const double t75 = c_phi_p*t13;
    const double t76 = c_phi_p*k_r1_2*m1*s_phi_r - t75;
    const double t77 = c_phi_p*t32;
    const double t78 = s_phi_p*t10;
    const double t79 = -s_phi_r*t78;
    const double t80 = t43 + t79;
    const double t81 = -t80;
    const double t82 = -c_phi_r*t78 + t44;
    const double t83 = t1*t73 + t24*t74 + t5*t77 + t6*t81 - t61*t76 + t82*t9;
    const double t84 = c_phi_y*t30 + t67;
    const double t85 = k_z1_1*t28;
    const double t86 = c_phi_p*c_phi_r*c_phi_y*m1*t38 - c_phi_y*t85 - k_z1_0*t45;
    const double t87 = t34*t83 + t40*t86 + t46*t62 + t69*t84;
    C[4] = qd4*(-t57*t58 - t58*t59 - t60*t61) + t16*t62 + t34*t65 + t40*t72 + t68*t69 + t87;
    C[32] = ((1.0/2.0))*qd3*t16 + ((1.0/2.0))*qd5*t65 + ((1.0/2.0))*qd6*t68 + ((1.0/2.0))*qd7*t72 - t87;
    const double t88 = c_phi_p*t76;
    const double t89 = (c_phi_p*c_phi_p);
    const double t90 = t10*t89;
    const double t91 = t22 - t78;
    const double t92 = -t5*t90 + t6*t91 - t75*t9;
    const double t93 = c_phi_p*k_z1_1*t14 - k_r1_2*k_z1_0*m1*s_phi_p;
    const double t94 = -t93;
    const double t95 = t27*t53;
    const double t96 = k_z1_0*t20 + t95;
    const double t97 = s_phi_p*t53;
    const double t98 = k_z1_1*t20 + t97;
    const double t99 = t24*t96 + t6*t94 + t9*t98;
    const double t100 = s_phi_y*t43 + t64;
    const double t101 = k_z1_1*t44;
    const double t102 = -k_z1_0*t51 + m1*t38*t48 - s_phi_y*t101;
    const double t103 = t100*t69 + t102*t40 + t17*t65 + t52*t62;
    C[5] = qd5*(-s_phi_y*t88 + t29*t50 + t32*t48) + t103 + t17*t83 + t33*t62 + t40*t99 + t69*t92;
    C[40] = ((1.0/2.0))*qd3*t33 + ((1.0/2.0))*qd4*t83 + ((1.0/2.0))*qd6*t92 + ((1.0/2.0))*qd7*t99 - t103;
    const double t104 = t24*t7;
    const double t105 = t7*t9;
    const double t106 = k_z1_0*t104 + k_z1_1*t105;
    const double t107 = t17*t68;
    const double t108 = t34*t92;
    const double t109 = t100*t34 + t17*t84;
    C[6] = qd3*t42 + qd6*(-t3*t9 - t58) + qd7*t106 + t107 + t108 + t109;
    C[48] = -t107 - t108 + t109;
    const double t110 = k_z1_1*t53;
    const double t111 = (k_z1_0*k_z1_0);
    const double t112 = t111*t7;
    const double t113 = (k_z1_1*k_z1_1);
    const double t114 = t113*t7;
    const double t115 = -t112 - t114;
    const double t116 = t17*t72 + t34*t99 + t55*t62;
    C[7] = qd6*t106 + qd7*(-k_z1_0*t54 + t110*t24 + t115*t6) + t102*t34 + t116 + t17*t86 + t39*t62;
    C[56] = ((1.0/2.0))*qd3*t39 + ((1.0/2.0))*qd4*t86 + ((1.0/2.0))*qd5*t102 - t116;
    const double t117 = t47*t7;
    const double t118 = c_phi_p*s_phi_y*t15 - c_phi_r*t64 - t12*t49;
    const double t119 = t118*t17;
    const double t120 = c_phi_p*s_phi_y;
    const double t121 = t120*t23 - t26*t47 + t29*t47 - t31*t49 + t32*t50;
    const double t122 = t121*t34;
    const double t123 = k_z1_0*t117;
    const double t124 = m1*t38*t50 - t123;
    const double t125 = t124*t40;
    const double t126 = t10*t47;
    const double t127 = t4*t44;
    const double t128 = t0*t43 - t127;
    const double t129 = -t105 + t3*t6;
    const double t130 = t49*t53;
    const double t131 = -t123 - t130;
    const double t132 = t128*t17 + t129*t34 + t131*t40;
    C[11] = qd3*(-t117 + t3*t50) + qd6*t126 + t119 + t122 + t125 + t132;
    C[25] = -t119 - t122 - t125 + t132;
    const double t133 = t10*t120;
    const double t134 = s_phi_p*s_phi_y;
    const double t135 = c_phi_p*c_phi_y*t60 - s_phi_r*t11 - t12*t6;
    const double t136 = t4*t66;
    const double t137 = t13*t47 + t136 + t21*t49;
    const double t138 = k_z1_1*t49;
    const double t139 = c_phi_p*s_phi_y*t71 - k_z1_1*t19*t47 - t138*t14;
    const double t140 = t0*t77 + t120*t74 - t134*t76 + t4*t73 + t47*t81 + t49*t82;
    const double t141 = s_phi_y*t30 + t136;
    const double t142 = c_phi_p*c_phi_r*m1*s_phi_y*t38 - k_z1_0*t127 - s_phi_y*t85;
    const double t143 = t128*t62 + t140*t34 + t141*t69 + t142*t40;
    C[12] = qd4*(-t133*t57 - t133*t59 - t134*t60) + t118*t62 + t135*t34 + t137*t69 + t139*t40 + t143;
    C[33] = ((1.0/2.0))*qd3*t118 + ((1.0/2.0))*qd5*t135 + ((1.0/2.0))*qd6*t137 + ((1.0/2.0))*qd7*t139 - t143;
    const double t144 = -t0*t90 + t47*t91 - t49*t75;
    const double t145 = t120*t96 + t47*t94 + t49*t98;
    const double t146 = k_r1_0*m1*t9 - t24*t3;
    const double t147 = -k_z1_0*t105 + k_z1_1*t104 + t53*t6;
    const double t148 = t129*t62 + t135*t17 + t146*t69 + t147*t40;
    C[13] = qd5*(c_phi_y*t88 + t29*t9 + t32*t6) + t121*t62 + t140*t17 + t144*t69 + t145*t40 + t148;
    C[41] = ((1.0/2.0))*qd3*t121 + ((1.0/2.0))*qd4*t140 + ((1.0/2.0))*qd6*t144 + ((1.0/2.0))*qd7*t145 - t148;
    const double t149 = k_z1_0*s_phi_y*t44 + t138*t7;
    const double t150 = t137*t17;
    const double t151 = t144*t34;
    const double t152 = t141*t17 + t146*t34;
    C[14] = qd3*t126 + qd6*(-t133 - t3*t49) + qd7*t149 + t150 + t151 + t152;
    C[49] = -t150 - t151 + t152;
    const double t153 = t131*t62;
    const double t154 = t139*t17;
    const double t155 = t145*t34;
    const double t156 = t124*t62 + t142*t17 + t147*t34;
    C[15] = qd6*t149 + qd7*(-k_z1_0*t130 + t110*t120 + t115*t47) + t153 + t154 + t155 + t156;
    C[57] = -t153 - t154 - t155 + t156;
    const double t157 = s_phi_p*t15;
    const double t158 = t157*t17;
    const double t159 = -t74;
    const double t160 = t159*t17;
    const double t161 = -t96;
    const double t162 = c_phi_p*c_phi_r*t29 - s_phi_p*t23 - t27*t32 - t57*t90 - t59*t90;
    const double t163 = t162*t34;
    C[19] = -qd3*t23 + qd6*t26 + qd7*t161 - t158 + t160 + t163;
    C[26] = t158 + t160 - t163;
    const double t164 = t43*t57 + t43*t59 + t79;
    const double t165 = -s_phi_p*t71 - t101*t57 - t101*t59;
    const double t166 = t157*t62;
    const double t167 = c_phi_p*c_phi_r*t81 + c_phi_p*s_phi_r*t82 - c_phi_r*s_phi_p*t32 - s_phi_p*s_phi_r*t29 - s_phi_p*t74 - t88;
    const double t168 = k_r1_2*k_z1_0*m1*s_phi_p*s_phi_r - s_phi_p*t70 - t101;
    const double t169 = t159*t62 + t167*t34 + t168*t40 + t69*t80;
    C[20] = qd4*(t57*t78 + t59*t78 - t63) + t164*t69 + t165*t40 - t166 + t169;
    C[34] = ((1.0/2.0))*qd6*t164 + ((1.0/2.0))*qd7*t165 - t166 - t169;
    const double t170 = -s_phi_r*t13*t89 + t25*t78 + t25*t91;
    const double t171 = -s_phi_p*t96 + t25*t94 + t27*t98;
    const double t172 = t162*t62 + t167*t17 + t170*t69 + t171*t40;
    C[21] = t172;
    C[42] = t172;
    const double t173 = t164*t17 + t170*t34;
    C[22] = qd3*t26 - qd6*t91 + qd7*t93 + t17*t80 + t173;
    C[50] = ((1.0/2.0))*qd4*t80 - t173;
    const double t174 = t165*t17 + t171*t34;
    C[23] = qd3*t161 + qd6*t93 + qd7*(c_phi_p*c_phi_r*t115 - k_z1_0*t95 - k_z1_1*t97) + t168*t17 + t174;
    C[58] = ((1.0/2.0))*qd4*t168 - t174;
    const double t175 = 2.0*k_Ib1_01;
    const double t176 = -2.0*k_r1_0*k_r1_1*m1 + t175;
    const double t177 = -t176;
    const double t178 = k_Ib1_02*k_z1_1;
    const double t179 = 2.0*t178;
    const double t180 = k_r1_1*k_z1_0;
    const double t181 = t180*t7;
    const double t182 = 2.0*t181;
    const double t183 = 2.0*t53;
    const double t184 = k_r1_2*t183;
    const double t185 = t179 - t182 + t184;
    C[27] = t177*t69 + t185*t40;
    const double t186 = ((1.0/2.0))*qd0;
    const double t187 = t186*t46;
    const double t188 = ((1.0/2.0))*qd1;
    const double t189 = t128*t188;
    const double t190 = ((1.0/2.0))*qd2;
    const double t191 = t159*t190;
    const double t192 = k_r1_0*t7;
    const double t193 = k_Ib1_02 - t192;
    const double t194 = I0xz + t193;
    const double t195 = c_phi_r*t194;
    const double t196 = k_Ib1_01 - k_r1_0*t3;
    const double t197 = I0xy + t196;
    const double t198 = s_phi_r*t197;
    const double t199 = (k_r1_1*k_r1_1)*m1;
    const double t200 = (k_r1_2*k_r1_2);
    const double t201 = m1*t200;
    const double t202 = k_Ib1_00 + t199 + t201;
    const double t203 = I0xx + t202;
    const double t204 = -c_phi_p*t203 - s_phi_p*t195 - s_phi_p*t198;
    const double t205 = t204*t34;
    const double t206 = t16*t186;
    const double t207 = t118*t188;
    const double t208 = k_r1_2*t3;
    const double t209 = k_Ib1_12 - t208;
    const double t210 = I0yz + t209;
    const double t211 = c_phi_r*t210;
    const double t212 = (k_r1_0*k_r1_0)*m1;
    const double t213 = k_Ib1_22 + t199 + t212;
    const double t214 = I0zz + t213;
    const double t215 = s_phi_r*t214;
    const double t216 = t211 - t215;
    const double t217 = c_phi_r*t216;
    const double t218 = s_phi_r*t210;
    const double t219 = k_Ib1_11 + t201 + t212;
    const double t220 = I0yy + t219;
    const double t221 = c_phi_r*t220;
    const double t222 = -t218 + t221;
    const double t223 = s_phi_r*t222;
    const double t224 = c_phi_r*t214;
    const double t225 = -t218 - t224;
    const double t226 = s_phi_r*t220;
    const double t227 = -t211 - t226;
    const double t228 = c_phi_r*t227 - s_phi_r*t225 - t217 - t223;
    const double t229 = t17*t228;
    const double t230 = -t195 - t198;
    const double t231 = -s_phi_p*t230 - t216*t27 + t222*t25 + t225*t25 + t227*t27;
    const double t232 = t231*t34;
    const double t233 = s_phi_r*t209;
    const double t234 = c_phi_r*t213;
    const double t235 = -t233 - t234;
    const double t236 = t235*t69;
    const double t237 = k_Ib1_02*k_z1_0;
    const double t238 = k_Ib1_12*k_z1_1;
    const double t239 = -k_z1_0*t192;
    const double t240 = k_z1_1*t208;
    const double t241 = t237 + t238 + t239 - t240;
    const double t242 = c_phi_r*t241;
    const double t243 = k_Ib1_01*k_z1_0;
    const double t244 = k_Ib1_11*k_z1_1;
    const double t245 = k_z1_1*t201;
    const double t246 = k_r1_0*t53;
    const double t247 = t243 + t244 + t245 - t246;
    const double t248 = s_phi_r*t247;
    const double t249 = -t242 - t248;
    const double t250 = t249*t40;
    const double t251 = t157*t190;
    const double t252 = -t209;
    const double t253 = k_Ib1_00 - k_Ib1_11;
    const double t254 = t199 - t212 + t253;
    const double t255 = c_phi_r*t254 - s_phi_r*t252;
    const double t256 = -k_Ib1_12*k_z1_1 + t237;
    const double t257 = -t239 - t240 - t256;
    const double t258 = k_Ib1_00*k_z1_1;
    const double t259 = k_Ib1_01*k_z1_0 + k_Ib1_22*k_z1_1 - t245 - t246 - t258;
    const double t260 = c_phi_r*t257 - s_phi_r*t259;
    const double t261 = t255*t69 + t260*t40;
    C[28] = t187 + t189 + t191 + t205 - t206 - t207 - t229 - t232 - t236 - t250 + t251 + t261;
    C[35] = qd3*t230 - t187 - t189 - t191 - t205 + t206 + t207 + t229 + t232 + t236 + t250 - t251 + t261;
    const double t262 = -s_phi_p*t177 + t25*t252 + t254*t27;
    const double t263 = -s_phi_p*t185 + t25*t259 + t257*t27;
    const double t264 = c_phi_p*t211;
    const double t265 = -c_phi_p*t215 + t264;
    const double t266 = c_phi_p*t218;
    const double t267 = c_phi_p*t221 - t266;
    const double t268 = c_phi_p*t224 - s_phi_p*t194 + t266;
    const double t269 = c_phi_r*t268;
    const double t270 = c_phi_p*t226 - s_phi_p*t197 + t264;
    const double t271 = s_phi_r*t270;
    const double t272 = c_phi_r*t267 - s_phi_r*t265 - t269 - t271;
    const double t273 = c_phi_r*t197;
    const double t274 = s_phi_r*t194;
    const double t275 = c_phi_p*t273 - c_phi_p*t274;
    const double t276 = -s_phi_p*t275 + t25*t265 + t25*t270 + t267*t27 - t268*t27;
    const double t277 = t209*t25 - t213*t27;
    const double t278 = -t241*t27 + t247*t25;
    const double t279 = t121*t188 - t129*t188 + t162*t190 + t17*t272 + t186*t33 - t186*t52 + t276*t34 + t277*t69 + t278*t40;
    C[29] = ((1.0/2.0))*qd4*t204 + ((1.0/2.0))*qd6*t262 + ((1.0/2.0))*qd7*t263 - t279;
    C[43] = qd3*t275 + t17*t204 + t262*t69 + t263*t40 + t279;
    const double t280 = k_z1_0*t175;
    const double t281 = k_z1_1*t253;
    const double t282 = m1*t180 + t53;
    const double t283 = k_r1_0*t282 + k_z1_0*t196 + k_z1_1*t199 - k_z1_1*t202 - t280 + t281;
    const double t284 = -t17*t235 + t17*t255 + t177*t62 + t262*t34 - t277*t34 + t283*t40;
    C[30] = qd6*t252 + t259*t40 + t284;
    C[51] = ((1.0/2.0))*qd7*t259 - t284;
    const double t285 = 2.0*k_z1_1;
    const double t286 = -t256;
    const double t287 = k_z1_1*t286;
    const double t288 = k_r1_2*k_z1_0;
    const double t289 = -t113*t208 + t183*t288 + t237*t285 - t282*t288 + t287;
    const double t290 = -t124*t188 + t131*t188 - t17*t249 + t17*t260 + t185*t62 - t186*t39 + t186*t55 + t259*t69 + t263*t34 - t278*t34;
    C[31] = qd7*t289 + t283*t69 + t290;
    C[59] = ((1.0/2.0))*qd6*t283 - t290;
    const double t291 = s_phi_r*t193;
    const double t292 = c_phi_r*t176 - t291;
    const double t293 = -c_phi_r*t291 + c_phi_r*t292;
    const double t294 = k_Ib1_12*k_z1_0;
    const double t295 = 2.0*t294;
    const double t296 = -t295;
    const double t297 = 2.0*k_r1_0*k_r1_2*k_z1_1*m1 - t179 - t182 - t296;
    C[54] = t297*t40;
    const double t298 = k_r1_1*t53;
    const double t299 = k_Ib1_01*k_z1_1;
    const double t300 = -k_Ib1_11*k_z1_0 + k_Ib1_22*k_z1_0 + t299;
    const double t301 = k_z1_0*m1*t200 - t298 - t300;
    const double t302 = c_phi_r*t301;
    const double t303 = -s_phi_r*t297 + t302;
    const double t304 = t37*t7;
    const double t305 = t184 + t296 + 2.0*t304;
    const double t306 = s_phi_r*t301;
    const double t307 = c_phi_r*t305 - t306;
    const double t308 = c_phi_r*t307 - s_phi_r*t303;
    C[36] = t228*t62 + t293*t69 + t308*t40;
    const double t309 = -c_phi_p*t197 - s_phi_p*t211 - s_phi_p*t226;
    const double t310 = -c_phi_p*t194 - s_phi_p*t218 - s_phi_p*t224;
    const double t311 = qd4*(c_phi_r*t309 - s_phi_r*t310);
    const double t312 = c_phi_p*t193;
    const double t313 = -s_phi_p*t255 + t27*t292 + t312*t57;
    const double t314 = -s_phi_p*t260 + t25*t303 + t27*t307;
    const double t315 = c_phi_p*c_phi_r*t310 + c_phi_p*s_phi_r*t309 - c_phi_p*(c_phi_p*t195 + c_phi_p*t198 - s_phi_p*t203) - s_phi_p*t204 - s_phi_p*t269 - s_phi_p*t271;
    const double t316 = -s_phi_p*t233 - s_phi_p*t234 - t312;
    const double t317 = k_Ib1_00*k_z1_0;
    const double t318 = k_z1_0*t201;
    const double t319 = -c_phi_p*(t298 + t299 + t317 + t318) - s_phi_p*t242 - s_phi_p*t248;
    const double t320 = -t135*t188 + t140*t188 + t167*t190 - t186*t65 + t186*t83 + t204*t62 + t315*t34 + t316*t69 + t319*t40;
    C[37] = ((1.0/2.0))*qd3*t231 + ((1.0/2.0))*qd4*(-c_phi_p*(t273 - t274) - s_phi_p*t217 - s_phi_p*t223) + ((1.0/2.0))*qd6*t313 + ((1.0/2.0))*qd7*t314 - (1.0/2.0)*t311 - t320;
    const double t321 = k_z1_0*t209 - k_z1_1*t193 + t178 + t181 - t294 - t304;
    const double t322 = k_z1_1*t175;
    const double t323 = m1*t37 - t53;
    const double t324 = -k_r1_1*t323 - k_z1_0*t212 + k_z1_0*t219 + k_z1_0*t253 - k_z1_1*t196 + t322;
    const double t325 = c_phi_r*t324 - s_phi_r*t321;
    const double t326 = t137*t188 - t141*t188 + t164*t190 + t17*t293 + t186*t68 - t186*t84 - t190*t80 + t255*t62 + t313*t34 - t316*t34 + t325*t40;
    C[38] = c_phi_r*qd6*t193 + t235*t62 + t303*t40 + t326;
    C[52] = ((1.0/2.0))*qd3*t235 + ((1.0/2.0))*qd7*t303 - t326;
    const double t327 = k_z1_0*(k_Ib1_22*k_z1_1 + t243 - t258) - k_z1_1*t300 + t38*(-k_z1_0*t10 - k_z1_1*t3);
    const double t328 = 2.0*k_z1_0;
    const double t329 = k_r1_2*k_z1_1;
    const double t330 = k_r1_0*t112 + k_z1_0*t286 + t183*t329 - t238*t328 + t323*t329;
    const double t331 = t139*t188 - t142*t188 + t165*t190 - t168*t190 + t17*t308 + t186*t72 - t186*t86 + t260*t62 + t303*t69 + t314*t34 - t319*t34;
    C[39] = qd7*(c_phi_r*t330 - s_phi_r*t327) + t249*t62 + t325*t69 + t331;
    C[60] = ((1.0/2.0))*qd3*t249 + ((1.0/2.0))*qd6*t325 - t331;
    const double t332 = c_phi_p*t291 - s_phi_p*t252;
    const double t333 = c_phi_r*t312 - s_phi_p*t254 + t176*t27;
    const double t334 = c_phi_r*t333 - s_phi_r*t332;
    const double t335 = c_phi_p*t302 - s_phi_p*t257 + t27*t305;
    const double t336 = c_phi_p*t306 - s_phi_p*t259 + t25*t297;
    const double t337 = c_phi_r*t335 - s_phi_r*t336;
    C[44] = t272*t62 + t311 + t320 + t334*t69 + t337*t40;
    const double t338 = -s_phi_p*t262 + t25*t332 + t27*t333;
    const double t339 = -s_phi_p*t263 + t25*t336 + t27*t335;
    C[45] = t17*t315 + t276*t62 + t338*t69 + t339*t40;
    const double t340 = -s_phi_p*t283 + t25*t321 + t27*t324;
    const double t341 = -t100*t186 + t144*t188 - t146*t188 + t17*t334 + t170*t190 + t186*t92 + t262*t62 + t338*t34 + t340*t40;
    C[46] = qd6*t332 + t17*t316 + t277*t62 + t336*t40 + t341;
    C[53] = ((1.0/2.0))*qd3*t277 + ((1.0/2.0))*qd4*t316 + ((1.0/2.0))*qd7*t336 - t341;
    const double t342 = -t102*t186 + t145*t188 - t147*t188 + t17*t337 + t171*t190 + t186*t99 + t263*t62 + t336*t69 + t339*t34;
    C[47] = qd7*(-s_phi_p*t289 + t25*t327 + t27*t330) + t17*t319 + t278*t62 + t340*t69 + t342;
    C[61] = ((1.0/2.0))*qd3*t278 + ((1.0/2.0))*qd4*t319 + ((1.0/2.0))*qd6*t340 - t342;
    const double t343 = t297*t69;
    const double t344 = t259*t62;
    const double t345 = t17*t303;
    const double t346 = t283*t62;
    const double t347 = t336*t34;
    const double t348 = t17*t325;
    const double t349 = k_z1_0*(2.0*t244 + 2.0*t245 - 2.0*t246 + t280) - k_z1_1*(2.0*t298 + 2.0*t317 + 2.0*t318 + t322) - t111*t175 + t113*t175 + t246*t328 + t281*t328 + t285*t298;
    C[63] = t349*t69 + t40*(t111*t179 - t111*t184 - t113*t184 - t113*t295 + t287*t328 + t38*(2.0*t112 + 2.0*t114));
    const double t350 = t349*t40;
    const double t351 = t34*t340;
    C[55] = qd7*t327 + t343 + t344 + t345 - t346 + t347 - t348 - t350 - t351;
    C[62] = qd6*t321 - t343 - t344 - t345 + t346 - t347 + t348 + t350 + t351;
}

/* G(q) = dU/dq, eq. (9), z up.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   G[8]: vector (output)
 */
void qrm_gravity(const double *q, const double *p, double *G)
{
    /* 41 operations after CSE */
    double qrm_ang[4], qrm_sin[4], qrm_cos[4];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[6];
    qrm_ang[3] = q[7];
    qrm__sincos(4, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_theta1 = qrm_sin[2];
    const double c_theta1 = qrm_cos[2];
    const double s_theta2 = qrm_sin[3];
    const double c_theta2 = qrm_cos[3];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double g = p[15];
    G[0] = 0;
    G[1] = 0;
    G[2] = g*(m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double t0 = c_phi_p*c_phi_r;
    const double t1 = g*m1;
    const double t2 = t0*t1;
    const double t3 = c_phi_p*s_phi_r;
    const double t4 = t1*t3;
    const double t5 = k_r1_1*t2 - k_r1_2*t4;
    G[3] = t5;
    const double t6 = s_phi_p*t1;
    const double t7 = k_r1_0*t4 + k_r1_1*t6;
    G[6] = t7;
    const double t8 = -k_r1_0*t2 - k_r1_2*t6;
    G[4] = c_phi_r*t8 - s_phi_r*t7;
    G[5] = -s_phi_p*t5 + t0*t7 + t3*t8;
    G[7] = k_z1_0*t5 + k_z1_1*t8;
}

/* h = C(q, q') q' + G(q), eq. (9).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   h[8]: vector (output)
 */
void qrm_bias(const double *q, const double *qd, const double *p, double *h)
{
    /* 304 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double qd3 = qd[3];
    const double qd4 = qd[4];
    const double qd5 = qd[5];
    const double qd6 = qd[6];
    const double qd7 = qd[7];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    const double g = p[15];
    const double t0 = qd5*s_phi_p;
    const double t1 = qd3 - t0;
    const double k_om_0 = t1;
    const double t2 = c_phi_r*qd4;
    const double t3 = c_phi_p*qd5;
    const double t4 = s_phi_r*t3;
    const double t5 = t2 + t4;
    const double k_om_1 = t5;
    const double t6 = qd4*s_phi_r;
    const double t7 = c_phi_r*t3 - t6;
    const double k_om_2 = t7;
    const double t8 = qd4*t3;
    const double k_al0_0 = k_om_1*qd6 - t8;
    const double t9 = -c_phi_p*c_phi_r*qd3*qd5 + qd3*t6 + t0*t6;
    const double k_al0_1 = -k_om_0*qd6 - t9;
    const double t10 = -qd3*t2 - qd3*t4 - t0*t2;
    const double k_al0_2 = t10;
    const double k_Om0_0 = k_om_0;
    const double k_Om0_1 = k_om_1;
    const double k_Om0_2 = k_om_2 + qd6;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double t11 = k_z1_1*qd7;
    const double k_al1_0 = -k_Om0_2*t11 + k_al0_0;
    const double t12 = k_z1_0*qd7;
    const double k_al1_1 = k_Om0_2*t12 + k_al0_1;
    const double k_al1_2 = k_al0_2 + qd7*(k_Om0_0*k_z1_1 - k_Om0_1*k_z1_0);
    const double k_Om1_0 = k_Om0_0 + t12;
    const double k_Om1_1 = k_Om0_1 + t11;
    const double k_Om1_2 = k_Om0_2;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double t13 = ((1.0/2.0))*l;
    const double k_r1_0 = -k_Q1_02*t13;
    const double k_r1_1 = -k_Q1_12*t13;
    const double k_r1_2 = -k_Q1_22*t13;
    const double t14 = I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02;
    const double t15 = I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02;
    const double t16 = I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02;
    const double k_Ib1_00 = k_Q1_00*t14 + k_Q1_01*t15 + k_Q1_02*t16;
    const double k_Ib1_01 = k_Q1_10*t14 + k_Q1_11*t15 + k_Q1_12*t16;
    const double k_Ib1_02 = k_Q1_20*t14 + k_Q1_22*t16;
    const double t17 = I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12;
    const double t18 = I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12;
    const double k_Ib1_11 = k_Q1_10*t17 + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*t18;
    const double k_Ib1_12 = k_Q1_20*t17 + k_Q1_22*t18;
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t19 = k_Om1_0*k_r1_1 - k_Om1_1*k_r1_0;
    const double t20 = -k_Om1_0*k_r1_2 + k_Om1_2*k_r1_0;
    const double k_a1_0 = k_Om1_1*t19 - k_Om1_2*t20 + k_al1_1*k_r1_2 - k_al1_2*k_r1_1;
    const double t21 = k_Om1_1*k_r1_2 - k_Om1_2*k_r1_1;
    const double k_a1_1 = -k_Om1_0*t19 + k_Om1_2*t21 - k_al1_0*k_r1_2 + k_al1_2*k_r1_0;
    const double k_a1_2 = k_Om1_0*t20 - k_Om1_1*t21 + k_al1_0*k_r1_1 - k_al1_1*k_r1_0;
    const double t22 = k_Ib1_02*k_Om1_0 + k_Ib1_12*k_Om1_1 + k_Ib1_22*k_Om1_2;
    const double t23 = k_Ib1_01*k_Om1_0 + k_Ib1_11*k_Om1_1 + k_Ib1_12*k_Om1_2;
    const double k_f1_0 = k_Ib1_00*k_al1_0 + k_Ib1_01*k_al1_1 + k_Ib1_02*k_al1_2 + k_Om1_1*t22 - k_Om1_2*t23;
    const double t24 = k_Ib1_00*k_Om1_0 + k_Ib1_01*k_Om1_1 + k_Ib1_02*k_Om1_2;
    const double k_f1_1 = k_Ib1_01*k_al1_0 + k_Ib1_11*k_al1_1 + k_Ib1_12*k_al1_2 - k_Om1_0*t22 + k_Om1_2*t24;
    const double k_f1_2 = k_Ib1_02*k_al1_0 + k_Ib1_12*k_al1_1 + k_Ib1_22*k_al1_2 + k_Om1_0*t23 - k_Om1_1*t24;
    const double t25 = k_a1_0*m1;
    const double t26 = c_phi_p*t25;
    const double t27 = s_phi_r*s_phi_y;
    const double t28 = c_phi_r*c_phi_y;
    const double t29 = k_a1_2*m1;
    const double t30 = c_phi_r*s_phi_y;
    const double t31 = k_a1_1*m1;
    h[0] = c_phi_y*t26 + t29*(s_phi_p*t28 + t27) + t31*(c_phi_y*s_phi_p*s_phi_r - t30);
    h[1] = s_phi_y*t26 + t29*(-c_phi_y*s_phi_r + s_phi_p*t30) + t31*(s_phi_p*t27 + t28);
    const double t32 = c_phi_p*c_phi_r;
    const double t33 = c_phi_p*s_phi_r;
    h[2] = g*(m0 + m1) - s_phi_p*t25 + t29*t32 + t31*t33;
    const double t34 = -t9;
    const double t35 = I0xz*t1 + I0yz*t5 + I0zz*t7;
    const double t36 = I0xy*t1 + I0yy*t5 + I0yz*t7;
    const double t37 = c_phi_p*g;
    const double t38 = m1*(c_phi_r*t37 + k_a1_2);
    const double t39 = k_a1_1 + s_phi_r*t37;
    const double t40 = k_r1_2*m1;
    const double t41 = k_f1_0 + k_r1_1*t38 - t39*t40;
    const double t42 = -I0xx*t8 + I0xy*t34 + I0xz*t10 + t35*t5 - t36*t7 + t41;
    h[3] = t42;
    const double t43 = I0xx*t1 + I0xy*t5 + I0xz*t7;
    const double t44 = -g*s_phi_p + k_a1_0;
    const double t45 = k_f1_1 - k_r1_0*t38 + t40*t44;
    h[7] = k_z1_0*t41 + k_z1_1*t45;
    const double t46 = -I0xy*t8 + I0yy*t34 + I0yz*t10 - t1*t35 + t43*t7 + t45;
    const double t47 = k_f1_2 + k_r1_0*m1*t39 - k_r1_1*m1*t44;
    h[6] = t47;
    const double t48 = -I0xz*t8 + I0yz*t34 + I0zz*t10 + t1*t36 - t43*t5 + t47;
    h[4] = c_phi_r*t46 - s_phi_r*t48;
    h[5] = -s_phi_p*t42 + t32*t48 + t33*t46;
}

/* M(q) and h = C(q, q') q' + G(q) of eq. (9) together, one CSE over
 * both: the sines, cosines and link frames once (Pinocchio's crba + nonLinearEffects).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M[64]: 8x8 row-major (output)
 *   h[8]: vector (output)
 */
void qrm_mass_matrix_and_bias(const double *q, const double *qd, const double *p, double *M, double *h)
{
    /* 459 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double qd3 = qd[3];
    const double qd4 = qd[4];
    const double qd5 = qd[5];
    const double qd6 = qd[6];
    const double qd7 = qd[7];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    const double g = p[15];
    M[1] = 0;
    M[8] = M[1];
    M[2] = 0;
    M[16] = M[2];
    M[10] = 0;
    M[17] = M[10];
    M[21] = 0;
    M[42] = M[21];
    const double t0 = qd5*s_phi_p;
    const double t1 = qd3 - t0;
    const double k_om_0 = t1;
    const double t2 = c_phi_r*qd4;
    const double t3 = c_phi_p*qd5;
    const double t4 = s_phi_r*t3;
    const double t5 = t2 + t4;
    const double k_om_1 = t5;
    const double t6 = qd4*s_phi_r;
    const double t7 = c_phi_r*t3 - t6;
    const double k_om_2 = t7;
    const double t8 = qd4*t3;
    const double k_al0_0 = k_om_1*qd6 - t8;
    const double t9 = -c_phi_p*c_phi_r*qd3*qd5 + qd3*t6 + t0*t6;
    const double k_al0_1 = -k_om_0*qd6 - t9;
    const double t10 = -qd3*t2 - qd3*t4 - t0*t2;
    const double k_al0_2 = t10;
    const double k_Om0_0 = k_om_0;
    const double k_Om0_1 = k_om_1;
    const double k_Om0_2 = k_om_2 + qd6;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double t11 = k_z1_1*qd7;
    const double k_al1_0 = -k_Om0_2*t11 + k_al0_0;
    const double t12 = k_z1_0*qd7;
    const double k_al1_1 = k_Om0_2*t12 + k_al0_1;
    const double k_al1_2 = k_al0_2 + qd7*(k_Om0_0*k_z1_1 - k_Om0_1*k_z1_0);
    const double k_Om1_0 = k_Om0_0 + t12;
    const double k_Om1_1 = k_Om0_1 + t11;
    const double k_Om1_2 = k_Om0_2;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double t13 = ((1.0/2.0))*l;
    const double k_r1_0 = -k_Q1_02*t13;
    const double k_r1_1 = -k_Q1_12*t13;
    const double k_r1_2 = -k_Q1_22*t13;
    const double t14 = I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02;
    const double t15 = I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02;
    const double t16 = I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02;
    const double k_Ib1_00 = k_Q1_00*t14 + k_Q1_01*t15 + k_Q1_02*t16;
    const double k_Ib1_01 = k_Q1_10*t14 + k_Q1_11*t15 + k_Q1_12*t16;
    const double k_Ib1_02 = k_Q1_20*t14 + k_Q1_22*t16;
    const double t17 = I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12;
    const double t18 = I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12;
    const double k_Ib1_11 = k_Q1_10*t17 + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*t18;
    const double k_Ib1_12 = k_Q1_20*t17 + k_Q1_22*t18;
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t19 = k_Om1_0*k_r1_1 - k_Om1_1*k_r1_0;
    const double t20 = -k_Om1_0*k_r1_2 + k_Om1_2*k_r1_0;
    const double k_a1_0 = k_Om1_1*t19 - k_Om1_2*t20 + k_al1_1*k_r1_2 - k_al1_2*k_r1_1;
    const double t21 = k_Om1_1*k_r1_2 - k_Om1_2*k_r1_1;
    const double k_a1_1 = -k_Om1_0*t19 + k_Om1_2*t21 - k_al1_0*k_r1_2 + k_al1_2*k_r1_0;
    const double k_a1_2 = k_Om1_0*t20 - k_Om1_1*t21 + k_al1_0*k_r1_1 - k_al1_1*k_r1_0;
    const double t22 = k_Ib1_02*k_Om1_0 + k_Ib1_12*k_Om1_1 + k_Ib1_22*k_Om1_2;
    const double t23 = k_Ib1_01*k_Om1_0 + k_Ib1_11*k_Om1_1 + k_Ib1_12*k_Om1_2;
    const double k_f1_0 = k_Ib1_00*k_al1_0 + k_Ib1_01*k_al1_1 + k_Ib1_02*k_al1_2 + k_Om1_1*t22 - k_Om1_2*t23;
    const double t24 = k_Ib1_00*k_Om1_0 + k_Ib1_01*k_Om1_1 + k_Ib1_02*k_Om1_2;
    const double k_f1_1 = k_Ib1_01*k_al1_0 + k_Ib1_11*k_al1_1 + k_Ib1_12*k_al1_2 - k_Om1_0*t22 + k_Om1_2*t24;
    const double k_f1_2 = k_Ib1_02*k_al1_0 + k_Ib1_12*k_al1_1 + k_Ib1_22*k_al1_2 + k_Om1_0*t23 - k_Om1_1*t24;
    const double t25 = m0 + m1;
    M[0] = t25;
    M[9] = t25;
    M[18] = t25;
    const double t26 = k_r1_0*m1;
    const double t27 = k_r1_2*m1;
    const double t28 = c_phi_p*c_phi_r;
    const double t29 = k_r1_1*m1;
    const double t30 = c_phi_p*s_phi_r;
    M[22] = s_phi_p*t29 + t26*t30;
    M[50] = M[22];
    const double t31 = -s_phi_p*t26 + t27*t28 + t29*t30;
    M[4] = c_phi_y*t31;
    M[32] = M[4];
    const double t32 = c_phi_p*s_phi_y;
    const double t33 = c_phi_r*c_phi_y;
    const double t34 = s_phi_r*s_phi_y;
    const double t35 = s_phi_p*t34 + t33;
    M[14] = k_r1_0*m1*t35 - t29*t32;
    M[49] = M[14];
    const double t36 = c_phi_r*s_phi_y;
    const double t37 = -c_phi_y*s_phi_r + s_phi_p*t36;
    const double t38 = t26*t32 + t27*t37 + t29*t35;
    const double t39 = -t38;
    M[3] = -s_phi_p*t39 + t31*t32;
    M[24] = M[3];
    M[5] = t39;
    M[40] = M[5];
    const double t40 = c_phi_p*c_phi_y;
    const double t41 = c_phi_y*s_phi_p*s_phi_r - t36;
    M[6] = k_r1_0*m1*t41 - t29*t40;
    M[48] = M[6];
    const double t42 = k_z1_1*t27;
    const double t43 = k_z1_0*t27;
    const double t44 = s_phi_p*t33 + t34;
    const double t45 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    M[23] = c_phi_p*c_phi_r*m1*t45 - s_phi_p*t42 - t30*t43;
    M[58] = M[23];
    const double t46 = m1*t45;
    M[7] = t40*t42 - t41*t43 + t44*t46;
    M[56] = M[7];
    M[15] = t32*t42 - t35*t43 + t37*t46;
    M[57] = M[15];
    const double t47 = -t31;
    M[12] = -s_phi_y*t47;
    M[33] = M[12];
    const double t48 = t26*t40 + t27*t44 + t29*t41;
    M[11] = -s_phi_p*t48 + t40*t47;
    M[25] = M[11];
    M[13] = t48;
    M[41] = M[13];
    const double t49 = -t48;
    M[19] = t32*t49 + t38*t40;
    M[26] = M[19];
    M[20] = c_phi_y*t49 - s_phi_y*t38;
    M[34] = M[20];
    const double t50 = (k_r1_1*k_r1_1)*m1;
    const double t51 = (k_r1_2*k_r1_2)*m1;
    const double t52 = k_Ib1_00 + t50 + t51;
    const double t53 = I0xx + t52;
    M[27] = t53;
    const double t54 = k_Ib1_01 - k_r1_0*t29;
    const double t55 = I0xy + t54;
    const double t56 = k_Ib1_02 - k_r1_0*t27;
    M[30] = t56;
    M[51] = M[30];
    const double t57 = I0xz + t56;
    const double t58 = c_phi_r*t55 - s_phi_r*t57;
    M[28] = t58;
    M[35] = M[28];
    const double t59 = -s_phi_p*t53 + t28*t57 + t30*t55;
    M[29] = t59;
    M[43] = M[29];
    const double t60 = k_z1_0*t52 + k_z1_1*t54;
    M[31] = t60;
    M[59] = M[31];
    const double t61 = k_Ib1_12 - k_r1_2*t29;
    const double t62 = I0yz + t61;
    const double t63 = s_phi_r*t62;
    const double t64 = (k_r1_0*k_r1_0)*m1;
    const double t65 = k_Ib1_11 + t51 + t64;
    const double t66 = I0yy + t65;
    const double t67 = c_phi_r*t66 - t63;
    const double t68 = c_phi_r*t62;
    const double t69 = k_Ib1_22 + t50 + t64;
    M[38] = c_phi_r*t61 - s_phi_r*t69;
    M[52] = M[38];
    M[46] = -s_phi_p*t56 + t28*t69 + t30*t61;
    M[53] = M[46];
    M[54] = t69;
    const double t70 = I0zz + t69;
    M[45] = -s_phi_p*t59 + t28*(c_phi_p*t63 - s_phi_p*t57 + t28*t70) + t30*(c_phi_p*t68 - s_phi_p*t55 + t30*t66);
    const double t71 = -s_phi_r*t70 + t68;
    M[36] = c_phi_r*t67 - s_phi_r*t71;
    M[37] = -s_phi_p*t58 + t28*t71 + t30*t67;
    M[44] = M[37];
    const double t72 = k_z1_0*t56 + k_z1_1*t61;
    M[55] = t72;
    M[62] = M[55];
    const double t73 = k_z1_0*t54 + k_z1_1*t65;
    M[39] = c_phi_r*t73 - s_phi_r*t72;
    M[60] = M[39];
    M[47] = -s_phi_p*t60 + t28*t72 + t30*t73;
    M[61] = M[47];
    M[63] = k_z1_0*t60 + k_z1_1*t73;
    const double t74 = k_a1_0*m1;
    const double t75 = k_a1_2*m1;
    const double t76 = k_a1_1*m1;
    h[0] = t40*t74 + t41*t76 + t44*t75;
    h[1] = t32*t74 + t35*t76 + t37*t75;
    h[2] = g*t25 - s_phi_p*t74 + t28*t75 + t30*t76;
    const double t77 = -t9;
    const double t78 = I0xz*t1 + I0yz*t5 + I0zz*t7;
    const double t79 = I0xy*t1 + I0yy*t5 + I0yz*t7;
    const double t80 = g*t28 + k_a1_2;
    const double t81 = g*t30 + k_a1_1;
    const double t82 = k_f1_0 - t27*t81 + t29*t80;
    const double t83 = -I0xx*t8 + I0xy*t77 + I0xz*t10 + t5*t78 - t7*t79 + t82;
    h[3] = t83;
    const double t84 = I0xx*t1 + I0xy*t5 + I0xz*t7;
    const double t85 = -g*s_phi_p + k_a1_0;
    const double t86 = k_f1_1 - t26*t80 + t27*t85;
    h[7] = k_z1_0*t82 + k_z1_1*t86;
    const double t87 = -I0xy*t8 + I0yy*t77 + I0yz*t10 - t1*t78 + t7*t84 + t86;
    const double t88 = k_f1_2 + t26*t81 - t29*t85;
    h[6] = t88;
    const double t89 = -I0xz*t8 + I0yz*t77 + I0zz*t10 + t1*t79 - t5*t84 + t88;
    h[4] = c_phi_r*t87 - s_phi_r*t89;
    h[5] = -s_phi_p*t83 + t28*t89 + t30*t87;
}

/* N(zeta) = -Mt12 / m, eq. (17).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   N[15]: 3x5 row-major (output)
 */
void qrm_locked_map(const double *zeta, const double *p, double *N)
{
    /* 154 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[2];
    qrm_ang[3] = zeta[3];
    qrm_ang[4] = zeta[4];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double t0 = s_phi_r*s_phi_y;
    const double t1 = c_phi_r*c_phi_y;
    const double t2 = s_phi_p*t1 + t0;
    const double t3 = k_r1_1*m1;
    const double t4 = c_phi_r*s_phi_y;
    const double t5 = c_phi_y*s_phi_p*s_phi_r - t4;
    const double t6 = k_r1_2*m1;
    const double t7 = t5*t6;
    N[0] = -w*(t2*t3 - t7);
    const double t8 = k_r1_0*m1;
    const double t9 = c_phi_r*t8;
    const double t10 = c_phi_r*t6 + s_phi_r*t3;
    N[1] = -w*(c_phi_p*c_phi_y*t10 - s_phi_r*t5*t8 - t2*t9);
    const double t11 = c_phi_p*c_phi_r;
    const double t12 = -c_phi_p*k_r1_2*m1*s_phi_r + t11*t3;
    N[10] = -t12*w;
    const double t13 = -t12;
    const double t14 = c_phi_p*c_phi_y;
    N[3] = -w*(k_r1_0*m1*t5 - t14*t3);
    const double t15 = s_phi_p*t6;
    const double t16 = t11*t8 + t15;
    const double t17 = c_phi_p*s_phi_r;
    const double t18 = s_phi_p*t3 + t17*t8;
    N[13] = -t18*w;
    const double t19 = -t18;
    N[2] = -w*(t13*t14 + t16*t5 + t19*t2);
    N[12] = -w*(-s_phi_p*t13 + t11*t19 + t16*t17);
    const double t20 = k_z1_1*t6;
    const double t21 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    N[14] = -w*(c_phi_p*c_phi_r*m1*t21 - k_z1_0*t17*t6 - k_z1_1*t15);
    const double t22 = m1*t21;
    N[4] = -w*(-k_z1_0*t7 + t14*t20 + t2*t22);
    const double t23 = -c_phi_y*s_phi_r + s_phi_p*t4;
    const double t24 = s_phi_p*t0 + t1;
    N[6] = -w*(c_phi_p*s_phi_y*t10 - s_phi_r*t24*t8 - t23*t9);
    const double t25 = t24*t6;
    N[5] = -w*(t23*t3 - t25);
    const double t26 = c_phi_p*s_phi_y;
    N[7] = -w*(t13*t26 + t16*t24 + t19*t23);
    N[8] = -w*(k_r1_0*m1*t24 - t26*t3);
    N[9] = -w*(-k_z1_0*t25 + t20*t26 + t22*t23);
    const double t27 = c_phi_p*t8;
    N[11] = -w*(-(c_phi_r*c_phi_r)*t27 - s_phi_p*t10 - (s_phi_r*s_phi_r)*t27);
}

/* B(zeta) = [[I3, N], [0, I5]], q' = B nu, eq. (20).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   B[64]: 8x8 row-major (output)
 */
void qrm_B(const double *zeta, const double *p, double *B)
{
    /* 154 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[2];
    qrm_ang[3] = zeta[3];
    qrm_ang[4] = zeta[4];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    B[0] = 1;
    B[1] = 0;
    B[2] = 0;
    B[8] = 0;
    B[9] = 1;
    B[10] = 0;
    B[16] = 0;
    B[17] = 0;
    B[18] = 1;
    B[24] = 0;
    B[25] = 0;
    B[26] = 0;
    B[27] = 1;
    B[28] = 0;
    B[29] = 0;
    B[30] = 0;
    B[31] = 0;
    B[32] = 0;
    B[33] = 0;
    B[34] = 0;
    B[35] = 0;
    B[36] = 1;
    B[37] = 0;
    B[38] = 0;
    B[39] = 0;
    B[40] = 0;
    B[41] = 0;
    B[42] = 0;
    B[43] = 0;
    B[44] = 0;
    B[45] = 1;
    B[46] = 0;
    B[47] = 0;
    B[48] = 0;
    B[49] = 0;
    B[50] = 0;
    B[51] = 0;
    B[52] = 0;
    B[53] = 0;
    B[54] = 1;
    B[55] = 0;
    B[56] = 0;
    B[57] = 0;
    B[58] = 0;
    B[59] = 0;
    B[60] = 0;
    B[61] = 0;
    B[62] = 0;
    B[63] = 1;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double t0 = s_phi_r*s_phi_y;
    const double t1 = c_phi_r*c_phi_y;
    const double t2 = s_phi_p*t1 + t0;
    const double t3 = k_r1_1*m1;
    const double t4 = c_phi_r*s_phi_y;
    const double t5 = c_phi_y*s_phi_p*s_phi_r - t4;
    const double t6 = k_r1_2*m1;
    const double t7 = t5*t6;
    B[3] = -w*(t2*t3 - t7);
    const double t8 = k_r1_0*m1;
    const double t9 = c_phi_r*t8;
    const double t10 = c_phi_r*t6 + s_phi_r*t3;
    B[4] = -w*(c_phi_p*c_phi_y*t10 - s_phi_r*t5*t8 - t2*t9);
    const double t11 = c_phi_p*c_phi_r;
    const double t12 = -c_phi_p*k_r1_2*m1*s_phi_r + t11*t3;
    B[19] = -t12*w;
    const double t13 = -t12;
    const double t14 = c_phi_p*c_phi_y;
    B[6] = -w*(k_r1_0*m1*t5 - t14*t3);
    const double t15 = s_phi_p*t6;
    const double t16 = t11*t8 + t15;
    const double t17 = c_phi_p*s_phi_r;
    const double t18 = s_phi_p*t3 + t17*t8;
    B[22] = -t18*w;
    const double t19 = -t18;
    B[5] = -w*(t13*t14 + t16*t5 + t19*t2);
    B[21] = -w*(-s_phi_p*t13 + t11*t19 + t16*t17);
    const double t20 = k_z1_1*t6;
    const double t21 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    B[23] = -w*(c_phi_p*c_phi_r*m1*t21 - k_z1_0*t17*t6 - k_z1_1*t15);
    const double t22 = m1*t21;
    B[7] = -w*(-k_z1_0*t7 + t14*t20 + t2*t22);
    const double t23 = -c_phi_y*s_phi_r + s_phi_p*t4;
    const double t24 = s_phi_p*t0 + t1;
    B[12] = -w*(c_phi_p*s_phi_y*t10 - s_phi_r*t24*t8 - t23*t9);
    const double t25 = t24*t6;
    B[11] = -w*(t23*t3 - t25);
    const double t26 = c_phi_p*s_phi_y;
    B[13] = -w*(t13*t26 + t16*t24 + t19*t23);
    B[14] = -w*(k_r1_0*m1*t24 - t26*t3);
    B[15] = -w*(-k_z1_0*t25 + t20*t26 + t22*t23);
    const double t27 = c_phi_p*t8;
    B[20] = -w*(-(c_phi_r*c_phi_r)*t27 - s_phi_p*t10 - (s_phi_r*s_phi_r)*t27);
}

/* M_S(zeta) = Mt22 + N^T Mt12, eq. (22).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M_S[25]: 5x5 row-major (output)
 */
void qrm_shape_mass_matrix(const double *zeta, const double *p, double *M_S)
{
    /* 229 operations after CSE */
    double qrm_ang[4], qrm_sin[4], qrm_cos[4];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[3];
    qrm_ang[3] = zeta[4];
    qrm__sincos(4, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_theta1 = qrm_sin[2];
    const double c_theta1 = qrm_cos[2];
    const double s_theta2 = qrm_sin[3];
    const double c_theta2 = qrm_cos[3];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double k_Ib1_00 = k_Q1_00*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_01*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_02*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_01 = k_Q1_10*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_11*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_12*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_02 = k_Q1_20*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_22*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_11 = k_Q1_10*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_12 = k_Q1_20*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_22*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t0 = m0*m1*w;
    const double t1 = (k_r1_1*k_r1_1)*t0;
    const double t2 = (k_r1_2*k_r1_2)*t0;
    const double t3 = I0xx + k_Ib1_00 + t1 + t2;
    M_S[0] = t3;
    const double t4 = k_r1_0*t0;
    const double t5 = I0xy + k_Ib1_01 - k_r1_1*t4;
    const double t6 = k_r1_2*t4;
    const double t7 = k_Ib1_02 - t6;
    M_S[3] = t7;
    M_S[15] = M_S[3];
    const double t8 = I0xz + t7;
    const double t9 = c_phi_r*t5 - s_phi_r*t8;
    M_S[1] = t9;
    M_S[5] = M_S[1];
    const double t10 = c_phi_p*c_phi_r;
    const double t11 = c_phi_p*s_phi_r;
    const double t12 = -s_phi_p*t3 + t10*t8 + t11*t5;
    M_S[2] = t12;
    M_S[10] = M_S[2];
    const double t13 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    const double t14 = k_r1_1*t0;
    const double t15 = k_Ib1_00*k_z1_0 + k_Ib1_01*k_z1_1;
    const double t16 = k_z1_0*t2 + t13*t14 + t15;
    M_S[4] = t16;
    M_S[20] = M_S[4];
    const double t17 = k_r1_2*t14;
    const double t18 = k_Ib1_12 - t17;
    const double t19 = I0yz + t18;
    const double t20 = s_phi_r*t19;
    const double t21 = (k_r1_0*k_r1_0)*t0;
    const double t22 = I0yy + k_Ib1_11 + t2 + t21;
    const double t23 = c_phi_r*t22 - t20;
    const double t24 = c_phi_r*t19;
    const double t25 = k_Ib1_22 + t1 + t21;
    M_S[8] = c_phi_r*t18 - s_phi_r*t25;
    M_S[16] = M_S[8];
    M_S[13] = -s_phi_p*t7 + t10*t25 + t11*t18;
    M_S[17] = M_S[13];
    M_S[18] = t25;
    const double t26 = I0zz + t25;
    M_S[12] = -s_phi_p*t12 + t10*(c_phi_p*t20 - s_phi_p*t8 + t10*t26) + t11*(c_phi_p*t24 - s_phi_p*t5 + t11*t22);
    const double t27 = -s_phi_r*t26 + t24;
    M_S[6] = c_phi_r*t23 - s_phi_r*t27;
    M_S[7] = -s_phi_p*t9 + t10*t27 + t11*t23;
    M_S[11] = M_S[7];
    const double t28 = k_Ib1_02*k_z1_0 + k_Ib1_12*k_z1_1 - k_z1_0*t6 - k_z1_1*t17;
    M_S[19] = t28;
    M_S[23] = M_S[19];
    const double t29 = k_Ib1_01*k_z1_0 + k_Ib1_11*k_z1_1;
    M_S[24] = (k_z1_0*k_z1_0)*t2 + k_z1_0*t15 + (k_z1_1*k_z1_1)*t2 + k_z1_1*t29 + t0*(t13*t13);
    const double t30 = k_z1_1*t2 - t13*t4 + t29;
    M_S[9] = c_phi_r*t30 - s_phi_r*t28;
    M_S[21] = M_S[9];
    M_S[14] = -s_phi_p*t16 + t10*t28 + t11*t30;
    M_S[22] = M_S[14];
}

/* C_S(zeta, zeta'), the Christoffel matrix of M_S, eq. (25).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   zeta_dot[5]: shape velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   C_S[25]: 5x5 row-major (output)
 */
void qrm_shape_coriolis_matrix(const double *zeta, const double *zeta_dot, const double *p, double *C_S)
{
    /* 818 operations after CSE */
    double qrm_ang[4], qrm_sin[4], qrm_cos[4];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[3];
    qrm_ang[3] = zeta[4];
    qrm__sincos(4, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_theta1 = qrm_sin[2];
    const double c_theta1 = qrm_cos[2];
    const double s_theta2 = qrm_sin[3];
    const double c_theta2 = qrm_cos[3];
    const double qd3 = zeta_dot[0];
    const double qd4 = zeta_dot[1];
    const double qd5 = zeta_dot[2];
    const double qd6 = zeta_dot[3];
    const double qd7 = zeta_dot[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_00 = c_theta2*k_Q0_00;
    const double k_Q1_01 = k_Q0_01;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_10 = c_theta2*k_Q0_10;
    const double k_Q1_11 = k_Q0_11;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_20 = -s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double k_Ib1_00 = k_Q1_00*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_01*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_02*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_01 = k_Q1_10*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_11*(I1xy*k_Q1_00 + I1yy*k_Q1_01 + I1yz*k_Q1_02) + k_Q1_12*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_02 = k_Q1_20*(I1xx*k_Q1_00 + I1xy*k_Q1_01 + I1xz*k_Q1_02) + k_Q1_22*(I1xz*k_Q1_00 + I1yz*k_Q1_01 + I1zz*k_Q1_02);
    const double k_Ib1_11 = k_Q1_10*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_11*(I1xy*k_Q1_10 + I1yy*k_Q1_11 + I1yz*k_Q1_12) + k_Q1_12*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_12 = k_Q1_20*(I1xx*k_Q1_10 + I1xy*k_Q1_11 + I1xz*k_Q1_12) + k_Q1_22*(I1xz*k_Q1_10 + I1yz*k_Q1_11 + I1zz*k_Q1_12);
    const double k_Ib1_22 = k_Q1_20*(I1xx*k_Q1_20 + I1xz*k_Q1_22) + k_Q1_22*(I1xz*k_Q1_20 + I1zz*k_Q1_22);
    const double t0 = 2.0*k_Ib1_01;
    const double t1 = -2.0*k_r1_0*k_r1_1*m0*m1*w + t0;
    const double t2 = -t1;
    const double t3 = ((1.0/2.0))*qd6;
    const double t4 = k_Ib1_02*k_z1_1;
    const double t5 = 2.0*t4;
    const double t6 = m0*m1*w;
    const double t7 = k_r1_1*k_z1_0*t6;
    const double t8 = 2.0*k_r1_2;
    const double t9 = t7*t8;
    const double t10 = k_r1_0*k_z1_1;
    const double t11 = k_r1_1*k_z1_0 - t10;
    const double t12 = t11*t6;
    const double t13 = t12*t8;
    const double t14 = t13 + t5 - t9;
    const double t15 = ((1.0/2.0))*qd7;
    C_S[0] = t14*t15 + t2*t3;
    const double t16 = k_r1_1*t6;
    const double t17 = k_r1_2*t16;
    const double t18 = k_Ib1_12 - t17;
    const double t19 = -t18;
    const double t20 = (k_r1_1*k_r1_1)*t6;
    const double t21 = (k_r1_0*k_r1_0)*t6;
    const double t22 = k_Ib1_00 - k_Ib1_11;
    const double t23 = t20 - t21 + t22;
    const double t24 = c_phi_r*t23 - s_phi_r*t19;
    const double t25 = k_r1_2*k_z1_1;
    const double t26 = t16*t25;
    const double t27 = k_r1_2*k_z1_0;
    const double t28 = k_r1_0*t6;
    const double t29 = -t27*t28;
    const double t30 = k_Ib1_02*k_z1_0;
    const double t31 = -k_Ib1_12*k_z1_1 + t30;
    const double t32 = -t26 - t29 - t31;
    const double t33 = k_Ib1_00*k_z1_1;
    const double t34 = (k_r1_2*k_r1_2);
    const double t35 = t34*t6;
    const double t36 = k_z1_1*t35;
    const double t37 = k_r1_0*t12;
    const double t38 = k_Ib1_01*k_z1_0 + k_Ib1_22*k_z1_1 - t33 - t36 - t37;
    const double t39 = c_phi_r*t32 - s_phi_r*t38;
    const double t40 = I0yz + t18;
    const double t41 = c_phi_r*t40;
    const double t42 = k_Ib1_22 + t20 + t21;
    const double t43 = I0zz + t42;
    const double t44 = s_phi_r*t43;
    const double t45 = t41 - t44;
    const double t46 = c_phi_r*t45;
    const double t47 = s_phi_r*t40;
    const double t48 = k_Ib1_11 + t21 + t35;
    const double t49 = I0yy + t48;
    const double t50 = c_phi_r*t49;
    const double t51 = -t47 + t50;
    const double t52 = s_phi_r*t51;
    const double t53 = c_phi_r*t43;
    const double t54 = -t47 - t53;
    const double t55 = s_phi_r*t49;
    const double t56 = -t41 - t55;
    const double t57 = c_phi_r*t56 - s_phi_r*t54 - t46 - t52;
    const double t58 = ((1.0/2.0))*qd4;
    const double t59 = k_r1_2*t28;
    const double t60 = k_Ib1_02 - t59;
    const double t61 = I0xz + t60;
    const double t62 = c_phi_r*t61;
    const double t63 = k_Ib1_01 - k_r1_1*t28;
    const double t64 = I0xy + t63;
    const double t65 = s_phi_r*t64;
    const double t66 = -t62 - t65;
    const double t67 = c_phi_p*c_phi_r;
    const double t68 = c_phi_p*s_phi_r;
    const double t69 = -s_phi_p*t66 - t45*t68 + t51*t67 + t54*t67 + t56*t68;
    const double t70 = ((1.0/2.0))*qd5;
    const double t71 = s_phi_r*t18;
    const double t72 = c_phi_r*t42;
    const double t73 = -t71 - t72;
    const double t74 = k_Ib1_12*k_z1_1;
    const double t75 = -t26 + t29 + t30 + t74;
    const double t76 = c_phi_r*t75;
    const double t77 = k_Ib1_01*k_z1_0;
    const double t78 = k_Ib1_11*k_z1_1;
    const double t79 = t36 - t37 + t77 + t78;
    const double t80 = s_phi_r*t79;
    const double t81 = -t76 - t80;
    const double t82 = k_Ib1_00 + t20 + t35;
    const double t83 = I0xx + t82;
    const double t84 = -c_phi_p*t83 - s_phi_p*t62 - s_phi_p*t65;
    const double t85 = t15*t81 + t3*t73 + t57*t58 + t69*t70 - t70*t84;
    C_S[1] = ((1.0/2.0))*qd6*t24 + ((1.0/2.0))*qd7*t39 - t85;
    C_S[5] = qd3*t66 + t15*t39 + t24*t3 + t85;
    const double t86 = -s_phi_p*t2 + t19*t67 + t23*t68;
    const double t87 = -s_phi_p*t14 + t32*t68 + t38*t67;
    const double t88 = c_phi_p*t41;
    const double t89 = -c_phi_p*t44 + t88;
    const double t90 = c_phi_p*t47;
    const double t91 = c_phi_p*t50 - t90;
    const double t92 = c_phi_p*t53 - s_phi_p*t61 + t90;
    const double t93 = c_phi_r*t92;
    const double t94 = c_phi_p*t55 - s_phi_p*t64 + t88;
    const double t95 = s_phi_r*t94;
    const double t96 = c_phi_r*t91 - s_phi_r*t89 - t93 - t95;
    const double t97 = c_phi_r*t64;
    const double t98 = s_phi_r*t61;
    const double t99 = c_phi_p*t97 - c_phi_p*t98;
    const double t100 = -s_phi_p*t99 + t67*t89 + t67*t94 + t68*t91 - t68*t92;
    const double t101 = t18*t67 - t42*t68;
    const double t102 = t67*t79 - t68*t75;
    const double t103 = t100*t70 + t101*t3 + t102*t15 + t58*t96;
    C_S[2] = ((1.0/2.0))*qd4*t84 + ((1.0/2.0))*qd6*t86 + ((1.0/2.0))*qd7*t87 - t103;
    C_S[10] = qd3*t99 + t103 + t15*t87 + t3*t86 + t58*t84;
    const double t104 = ((1.0/2.0))*qd3;
    const double t105 = k_z1_0*t0;
    const double t106 = k_z1_1*t22;
    const double t107 = t12 + t7;
    const double t108 = k_r1_0*t107 + k_z1_0*t63 + k_z1_1*t20 - k_z1_1*t82 - t105 + t106;
    const double t109 = -t101*t70 + t104*t2 + t108*t15 + t24*t58 - t58*t73 + t70*t86;
    C_S[3] = qd6*t19 + t109 + t15*t38;
    C_S[15] = ((1.0/2.0))*qd7*t38 - t109;
    const double t110 = 2.0*k_z1_1;
    const double t111 = -t31;
    const double t112 = k_z1_1*t111;
    const double t113 = (k_z1_1*k_z1_1);
    const double t114 = 2.0*t12;
    const double t115 = -t107*t27 + t110*t30 + t112 - t113*t17 + t114*t27;
    const double t116 = -t102*t70 + t104*t14 + t3*t38 + t39*t58 - t58*t81 + t70*t87;
    C_S[4] = qd7*t115 + t108*t3 + t116;
    C_S[20] = ((1.0/2.0))*qd6*t108 - t116;
    const double t117 = s_phi_r*t60;
    const double t118 = c_phi_r*t1 - t117;
    const double t119 = -c_phi_r*t117 + c_phi_r*t118;
    const double t120 = k_Ib1_12*k_z1_0;
    const double t121 = 2.0*t120;
    const double t122 = -t121;
    const double t123 = 2.0*k_r1_0*k_r1_2*k_z1_1*m0*m1*w - t122 - t5 - t9;
    C_S[18] = t123*t15;
    const double t124 = k_r1_1*t12;
    const double t125 = k_Ib1_01*k_z1_1;
    const double t126 = -k_Ib1_11*k_z1_0 + k_Ib1_22*k_z1_0 + t125;
    const double t127 = k_z1_0*m0*m1*t34*w - t124 - t126;
    const double t128 = c_phi_r*t127;
    const double t129 = -s_phi_r*t123 + t128;
    const double t130 = t10*t6;
    const double t131 = t122 + t13 + t130*t8;
    const double t132 = s_phi_r*t127;
    const double t133 = c_phi_r*t131 - t132;
    const double t134 = c_phi_r*t133 - s_phi_r*t129;
    C_S[6] = t104*t57 + t119*t3 + t134*t15;
    const double t135 = -c_phi_p*t64 - s_phi_p*t41 - s_phi_p*t55;
    const double t136 = -c_phi_p*t61 - s_phi_p*t47 - s_phi_p*t53;
    const double t137 = qd4*(c_phi_r*t135 - s_phi_r*t136);
    const double t138 = c_phi_p*t60;
    const double t139 = (c_phi_r*c_phi_r)*t138 - s_phi_p*t24 + t118*t68;
    const double t140 = -s_phi_p*t39 + t129*t67 + t133*t68;
    const double t141 = c_phi_p*c_phi_r*t136 + c_phi_p*s_phi_r*t135 - c_phi_p*(c_phi_p*t62 + c_phi_p*t65 - s_phi_p*t83) - s_phi_p*t84 - s_phi_p*t93 - s_phi_p*t95;
    const double t142 = -s_phi_p*t71 - s_phi_p*t72 - t138;
    const double t143 = k_Ib1_00*k_z1_0;
    const double t144 = -c_phi_p*(k_z1_0*t35 + t124 + t125 + t143) - s_phi_p*t76 - s_phi_p*t80;
    const double t145 = t104*t84 + t141*t70 + t142*t3 + t144*t15;
    C_S[7] = ((1.0/2.0))*qd3*t69 + ((1.0/2.0))*qd4*(-c_phi_p*(t97 - t98) - s_phi_p*t46 - s_phi_p*t52) + ((1.0/2.0))*qd6*t139 + ((1.0/2.0))*qd7*t140 - (1.0/2.0)*t137 - t145;
    const double t146 = -k_r1_2*t130 + k_r1_2*t7 + k_z1_0*t18 - k_z1_1*t60 - t120 + t4;
    const double t147 = k_z1_1*t0;
    const double t148 = -t12 + t130;
    const double t149 = -k_r1_1*t148 - k_z1_0*t21 + k_z1_0*t22 + k_z1_0*t48 - k_z1_1*t63 + t147;
    const double t150 = c_phi_r*t149 - s_phi_r*t146;
    const double t151 = t104*t24 + t119*t58 + t139*t70 - t142*t70 + t15*t150;
    C_S[8] = c_phi_r*qd6*t60 + t104*t73 + t129*t15 + t151;
    C_S[16] = ((1.0/2.0))*qd3*t73 + ((1.0/2.0))*qd7*t129 - t151;
    const double t152 = k_z1_0*(k_Ib1_22*k_z1_1 - t33 + t77) - k_z1_1*t126 + t11*(-k_z1_0*t28 - k_z1_1*t16);
    const double t153 = 2.0*k_z1_0;
    const double t154 = (k_z1_0*k_z1_0);
    const double t155 = k_z1_0*t111 + t114*t25 + t148*t25 - t153*t74 + t154*t59;
    const double t156 = t104*t39 + t129*t3 + t134*t58 + t140*t70 - t144*t70;
    C_S[9] = qd7*(c_phi_r*t155 - s_phi_r*t152) + t104*t81 + t150*t3 + t156;
    C_S[21] = ((1.0/2.0))*qd3*t81 + ((1.0/2.0))*qd6*t150 - t156;
    const double t157 = c_phi_p*t117 - s_phi_p*t19;
    const double t158 = c_phi_r*t138 - s_phi_p*t23 + t1*t68;
    const double t159 = c_phi_r*t158 - s_phi_r*t157;
    const double t160 = c_phi_p*t128 - s_phi_p*t32 + t131*t68;
    const double t161 = c_phi_p*t132 - s_phi_p*t38 + t123*t67;
    const double t162 = c_phi_r*t160 - s_phi_r*t161;
    C_S[11] = t104*t96 + t137 + t145 + t15*t162 + t159*t3;
    const double t163 = -s_phi_p*t86 + t157*t67 + t158*t68;
    const double t164 = -s_phi_p*t87 + t160*t68 + t161*t67;
    C_S[12] = t100*t104 + t141*t58 + t15*t164 + t163*t3;
    const double t165 = -s_phi_p*t108 + t146*t67 + t149*t68;
    const double t166 = t104*t86 + t15*t165 + t159*t58 + t163*t70;
    C_S[13] = qd6*t157 + t101*t104 + t142*t58 + t15*t161 + t166;
    C_S[17] = ((1.0/2.0))*qd3*t101 + ((1.0/2.0))*qd4*t142 + ((1.0/2.0))*qd7*t161 - t166;
    const double t167 = t104*t87 + t161*t3 + t162*t58 + t164*t70;
    C_S[14] = qd7*(-s_phi_p*t115 + t152*t67 + t155*t68) + t102*t104 + t144*t58 + t165*t3 + t167;
    C_S[22] = ((1.0/2.0))*qd3*t102 + ((1.0/2.0))*qd4*t144 + ((1.0/2.0))*qd6*t165 - t167;
    const double t168 = t123*t3;
    const double t169 = t104*t38;
    const double t170 = t129*t58;
    const double t171 = t104*t108;
    const double t172 = t161*t70;
    const double t173 = k_z1_0*(t105 + t110*t35 - 2.0*t37 + 2.0*t78) - k_z1_1*(2.0*t124 + 2.0*t143 + t147 + t153*t35) + t0*t113 - t0*t154 + t106*t153 + t110*t124 + t153*t37;
    const double t174 = t15*t173;
    const double t175 = t150*t58;
    const double t176 = t165*t70;
    C_S[19] = qd7*t152 + t168 + t169 + t170 - t171 + t172 - t174 - t175 - t176;
    C_S[23] = qd6*t146 - t168 - t169 - t170 + t171 - t172 + t174 + t175 + t176;
    const double t177 = t6*t8;
    C_S[24] = t15*(t11*(t113*t177 + t154*t177) + t112*t153 - t113*t121 - t113*t13 - t13*t154 + t154*t5) + t173*t3;
}

/* N'(zeta, zeta') zeta' (the B' nu term of q'' = B nu' + B' nu).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   zeta_dot[5]: shape velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   Ndot_zd[3]: vector (output)
 */
void qrm_locked_map_rate(const double *zeta, const double *zeta_dot, const double *p, double *Ndot_zd)
{
    /* 121 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[2];
    qrm_ang[3] = zeta[3];
    qrm_ang[4] = zeta[4];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double qd3 = zeta_dot[0];
    const double qd4 = zeta_dot[1];
    const double qd5 = zeta_dot[2];
    const double qd6 = zeta_dot[3];
    const double qd7 = zeta_dot[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double t0 = qd5*s_phi_p;
    const double k_om_0 = qd3 - t0;
    const double t1 = c_phi_r*qd4;
    const double t2 = c_phi_p*qd5;
    const double t3 = s_phi_r*t2;
    const double k_om_1 = t1 + t3;
    const double t4 = qd4*s_phi_r;
    const double k_om_2 = c_phi_r*t2 - t4;
    const double k_al0_0 = k_om_1*qd6 - qd4*t2;
    const double k_al0_1 = c_phi_p*c_phi_r*qd3*qd5 - k_om_0*qd6 - qd3*t4 - t0*t4;
    const double k_al0_2 = -qd3*t1 - qd3*t3 - t0*t1;
    const double k_Om0_0 = k_om_0;
    const double k_Om0_1 = k_om_1;
    const double k_Om0_2 = k_om_2 + qd6;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double t5 = k_z1_1*qd7;
    const double k_al1_0 = -k_Om0_2*t5 + k_al0_0;
    const double t6 = k_z1_0*qd7;
    const double k_al1_1 = k_Om0_2*t6 + k_al0_1;
    const double k_al1_2 = k_al0_2 + qd7*(k_Om0_0*k_z1_1 - k_Om0_1*k_z1_0);
    const double k_Om1_0 = k_Om0_0 + t6;
    const double k_Om1_1 = k_Om0_1 + t5;
    const double k_Om1_2 = k_Om0_2;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double t7 = ((1.0/2.0))*l;
    const double k_r1_0 = -k_Q1_02*t7;
    const double k_r1_1 = -k_Q1_12*t7;
    const double k_r1_2 = -k_Q1_22*t7;
    const double t8 = k_Om1_0*k_r1_1 - k_Om1_1*k_r1_0;
    const double t9 = -k_Om1_0*k_r1_2 + k_Om1_2*k_r1_0;
    const double k_a1_0 = k_Om1_1*t8 - k_Om1_2*t9 + k_al1_1*k_r1_2 - k_al1_2*k_r1_1;
    const double t10 = k_Om1_1*k_r1_2 - k_Om1_2*k_r1_1;
    const double k_a1_1 = -k_Om1_0*t8 + k_Om1_2*t10 - k_al1_0*k_r1_2 + k_al1_2*k_r1_0;
    const double k_a1_2 = k_Om1_0*t9 - k_Om1_1*t10 + k_al1_0*k_r1_1 - k_al1_1*k_r1_0;
    const double t11 = k_a1_0*m1;
    const double t12 = c_phi_p*t11;
    const double t13 = s_phi_r*s_phi_y;
    const double t14 = c_phi_r*c_phi_y;
    const double t15 = k_a1_2*m1;
    const double t16 = c_phi_r*s_phi_y;
    const double t17 = k_a1_1*m1;
    Ndot_zd[0] = -w*(c_phi_y*t12 + t15*(s_phi_p*t14 + t13) + t17*(c_phi_y*s_phi_p*s_phi_r - t16));
    Ndot_zd[1] = -w*(s_phi_y*t12 + t15*(-c_phi_y*s_phi_r + s_phi_p*t16) + t17*(s_phi_p*t13 + t14));
    Ndot_zd[2] = -w*(c_phi_p*c_phi_r*t15 + c_phi_p*s_phi_r*t17 - s_phi_p*t11);
}

/* R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r), Appendix A.
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   R0[9]: 3x3 row-major (output)
 */
void qrm_attitude(const double *zeta, double *R0)
{
    /* 18 operations after CSE */
    double qrm_ang[3], qrm_sin[3], qrm_cos[3];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm_ang[2] = zeta[2];
    qrm__sincos(3, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    R0[0] = c_phi_p*c_phi_y;
    R0[3] = c_phi_p*s_phi_y;
    R0[6] = -s_phi_p;
    R0[7] = c_phi_p*s_phi_r;
    R0[8] = c_phi_p*c_phi_r;
    const double t0 = c_phi_r*s_phi_y;
    R0[1] = c_phi_y*s_phi_p*s_phi_r - t0;
    R0[5] = -c_phi_y*s_phi_r + s_phi_p*t0;
    const double t1 = s_phi_r*s_phi_y;
    const double t2 = c_phi_r*c_phi_y;
    R0[2] = s_phi_p*t2 + t1;
    R0[4] = s_phi_p*t1 + t2;
}

/* T(Phi): body angular velocity omega_b = T(Phi) Phi', eq. (equ:angu_velocity).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   T[9]: 3x3 row-major (output)
 */
void qrm_euler_rate_map(const double *zeta, double *T)
{
    /* 4 operations after CSE */
    double qrm_ang[2], qrm_sin[2], qrm_cos[2];
    qrm_ang[0] = zeta[0];
    qrm_ang[1] = zeta[1];
    qrm__sincos(2, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    T[0] = 1;
    T[1] = 0;
    T[2] = -s_phi_p;
    T[3] = 0;
    T[4] = c_phi_r;
    T[5] = c_phi_p*s_phi_r;
    T[6] = 0;
    T[7] = -s_phi_r;
    T[8] = c_phi_p*c_phi_r;
}

/* eta_qm(q), the system centre of mass, eq. (3).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_qm[3]: vector (output)
 */
void qrm_system_com(const double *q, const double *p, double *eta_qm)
{
    /* 51 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double x = q[0];
    const double y = q[1];
    const double z = q[2];
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double t0 = k_r1_0*m1;
    const double t1 = c_phi_p*t0;
    const double t2 = s_phi_r*s_phi_y;
    const double t3 = c_phi_r*c_phi_y;
    const double t4 = k_r1_2*m1;
    const double t5 = c_phi_r*s_phi_y;
    const double t6 = k_r1_1*m1;
    eta_qm[0] = w*(c_phi_y*t1 + t4*(s_phi_p*t3 + t2) + t6*(c_phi_y*s_phi_p*s_phi_r - t5)) + x;
    eta_qm[1] = w*(s_phi_y*t1 + t4*(-c_phi_y*s_phi_r + s_phi_p*t5) + t6*(s_phi_p*t2 + t3)) + y;
    eta_qm[2] = w*(c_phi_p*c_phi_r*t4 + c_phi_p*s_phi_r*t6 - s_phi_p*t0) + z;
}

/* eta_ee(q), the end effector (Algorithm 1, line 6).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_ee[3]: vector (output)
 */
void qrm_end_effector(const double *q, const double *p, double *eta_ee)
{
    /* 42 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double x = q[0];
    const double y = q[1];
    const double z = q[2];
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double l = p[14];
    const double k_Q0_00 = c_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_ee_0 = -k_Q1_02*l;
    const double k_ee_1 = -k_Q1_12*l;
    const double k_ee_2 = -k_Q1_22*l;
    eta_ee[2] = c_phi_p*c_phi_r*k_ee_2 + c_phi_p*k_ee_1*s_phi_r - k_ee_0*s_phi_p + z;
    const double t0 = c_phi_p*k_ee_0;
    const double t1 = s_phi_r*s_phi_y;
    const double t2 = c_phi_r*c_phi_y;
    const double t3 = c_phi_r*s_phi_y;
    eta_ee[0] = c_phi_y*t0 + k_ee_1*(c_phi_y*s_phi_p*s_phi_r - t3) + k_ee_2*(s_phi_p*t2 + t1) + x;
    eta_ee[1] = k_ee_1*(s_phi_p*t1 + t2) + k_ee_2*(-c_phi_y*s_phi_r + s_phi_p*t3) + s_phi_y*t0 + y;
}

/* The arm's chain in the inertial frame: [eta0, joint origins 1..2, eta_ee]
 * as columns (drawing the arm; kinematics of Appendix A).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   P[12]: 3x4 row-major (output)
 */
void qrm_chain_points(const double *q, const double *p, double *P)
{
    /* 42 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double x = q[0];
    const double y = q[1];
    const double z = q[2];
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double l = p[14];
    P[0] = x;
    P[1] = x;
    P[2] = x;
    P[4] = y;
    P[5] = y;
    P[6] = y;
    P[8] = z;
    P[9] = z;
    P[10] = z;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_ee_0 = -k_Q1_02*l;
    const double k_ee_1 = -k_Q1_12*l;
    const double k_ee_2 = -k_Q1_22*l;
    P[11] = c_phi_p*c_phi_r*k_ee_2 + c_phi_p*k_ee_1*s_phi_r - k_ee_0*s_phi_p + z;
    const double t0 = c_phi_p*k_ee_0;
    const double t1 = s_phi_r*s_phi_y;
    const double t2 = c_phi_r*c_phi_y;
    const double t3 = c_phi_r*s_phi_y;
    P[3] = c_phi_y*t0 + k_ee_1*(c_phi_y*s_phi_p*s_phi_r - t3) + k_ee_2*(s_phi_p*t2 + t1) + x;
    P[7] = k_ee_1*(s_phi_p*t1 + t2) + k_ee_2*(-c_phi_y*s_phi_r + s_phi_p*t3) + s_phi_y*t0 + y;
}

/* J_ee = d eta_ee / dq.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   J_ee[24]: 3x8 row-major (output)
 */
void qrm_end_effector_jacobian(const double *q, const double *p, double *J_ee)
{
    /* 94 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double l = p[14];
    J_ee[0] = 1;
    J_ee[1] = 0;
    J_ee[2] = 0;
    J_ee[8] = 0;
    J_ee[9] = 1;
    J_ee[10] = 0;
    J_ee[16] = 0;
    J_ee[17] = 0;
    J_ee[18] = 1;
    J_ee[21] = 0;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_ee_0 = -k_Q1_02*l;
    const double k_ee_1 = -k_Q1_12*l;
    const double k_ee_2 = -k_Q1_22*l;
    const double t0 = s_phi_r*s_phi_y;
    const double t1 = c_phi_r*c_phi_y;
    const double t2 = s_phi_p*t1 + t0;
    const double t3 = c_phi_r*s_phi_y;
    const double t4 = c_phi_y*s_phi_r;
    const double t5 = -s_phi_p*t4 + t3;
    J_ee[3] = k_ee_1*t2 + k_ee_2*t5;
    const double t6 = k_ee_0*s_phi_p;
    const double t7 = c_phi_p*k_ee_2;
    const double t8 = c_phi_p*k_ee_1;
    J_ee[4] = -c_phi_y*t6 + t1*t7 + t4*t8;
    J_ee[12] = -s_phi_y*t6 + t0*t8 + t3*t7;
    J_ee[19] = c_phi_r*t8 - s_phi_r*t7;
    const double t9 = c_phi_p*k_ee_0;
    const double t10 = -c_phi_y*s_phi_r + s_phi_p*t3;
    const double t11 = s_phi_p*t0 + t1;
    J_ee[14] = k_ee_0*t11 - s_phi_y*t8;
    const double t12 = -t11;
    J_ee[5] = k_ee_1*t12 - k_ee_2*t10 - s_phi_y*t9;
    J_ee[11] = k_ee_1*t10 + k_ee_2*t12;
    const double t13 = -t5;
    J_ee[6] = -c_phi_y*t8 + k_ee_0*t13;
    J_ee[13] = c_phi_y*t9 + k_ee_1*t13 + k_ee_2*t2;
    const double t14 = k_z1_1*t7;
    const double t15 = k_ee_2*k_z1_0;
    const double t16 = -k_ee_0*k_z1_1 + k_ee_1*k_z1_0;
    J_ee[7] = c_phi_y*t14 - t13*t15 + t16*t2;
    J_ee[15] = s_phi_y*t14 + t10*t16 - t11*t15;
    const double t17 = k_ee_2*s_phi_p;
    J_ee[23] = c_phi_p*c_phi_r*t16 - c_phi_p*s_phi_r*t15 - k_z1_1*t17;
    const double t18 = k_ee_1*s_phi_p;
    J_ee[20] = -c_phi_r*t17 - s_phi_r*t18 - t9;
    J_ee[22] = s_phi_r*t9 + t18;
}

/* J_qm = d eta_qm / dq.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   J_qm[24]: 3x8 row-major (output)
 */
void qrm_system_com_jacobian(const double *q, const double *p, double *J_qm)
{
    /* 118 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    J_qm[0] = 1;
    J_qm[1] = 0;
    J_qm[2] = 0;
    J_qm[8] = 0;
    J_qm[9] = 1;
    J_qm[10] = 0;
    J_qm[16] = 0;
    J_qm[17] = 0;
    J_qm[18] = 1;
    J_qm[21] = 0;
    const double k_Q0_00 = c_theta1;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double t0 = s_phi_r*s_phi_y;
    const double t1 = c_phi_r*c_phi_y;
    const double t2 = s_phi_p*t1 + t0;
    const double t3 = k_r1_1*m1;
    const double t4 = c_phi_r*s_phi_y;
    const double t5 = c_phi_y*s_phi_r;
    const double t6 = -s_phi_p*t5 + t4;
    const double t7 = k_r1_2*m1;
    J_qm[3] = w*(t2*t3 + t6*t7);
    const double t8 = k_r1_0*m1;
    const double t9 = s_phi_p*t8;
    const double t10 = c_phi_p*t7;
    const double t11 = c_phi_p*t3;
    J_qm[4] = w*(-c_phi_y*t9 + t1*t10 + t11*t5);
    J_qm[12] = w*(-s_phi_y*t9 + t0*t11 + t10*t4);
    J_qm[19] = w*(c_phi_r*t11 - s_phi_r*t10);
    const double t12 = c_phi_p*t8;
    const double t13 = -c_phi_y*s_phi_r + s_phi_p*t4;
    const double t14 = s_phi_p*t0 + t1;
    J_qm[14] = w*(k_r1_0*m1*t14 - s_phi_y*t11);
    const double t15 = -t14;
    J_qm[5] = w*(-s_phi_y*t12 - t13*t7 + t15*t3);
    J_qm[11] = w*(t13*t3 + t15*t7);
    const double t16 = -t6;
    J_qm[6] = w*(-c_phi_y*t11 + k_r1_0*m1*t16);
    J_qm[13] = w*(c_phi_y*t12 + t16*t3 + t2*t7);
    const double t17 = k_z1_1*t10;
    const double t18 = k_z1_0*t7;
    const double t19 = -k_r1_0*k_z1_1 + k_r1_1*k_z1_0;
    const double t20 = m1*t19;
    J_qm[7] = w*(c_phi_y*t17 - t16*t18 + t2*t20);
    J_qm[15] = w*(s_phi_y*t17 + t13*t20 - t14*t18);
    const double t21 = s_phi_p*t7;
    J_qm[23] = w*(c_phi_p*c_phi_r*m1*t19 - c_phi_p*s_phi_r*t18 - k_z1_1*t21);
    const double t22 = s_phi_p*t3;
    J_qm[20] = w*(-c_phi_r*t21 - s_phi_r*t22 - t12);
    J_qm[22] = w*(s_phi_r*t12 + t22);
}

/* Algorithm 1: eta_qm^d = eta_ee^d + (eta_qm - eta_ee)(zeta^d).
 *   eta_ee_d[3]: desired end-effector position
 *   zeta_d[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_qm_d[3]: vector (output)
 */
void qrm_com_reference(const double *eta_ee_d, const double *zeta_d, const double *p, double *eta_qm_d)
{
    /* 60 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = zeta_d[0];
    qrm_ang[1] = zeta_d[1];
    qrm_ang[2] = zeta_d[2];
    qrm_ang[3] = zeta_d[3];
    qrm_ang[4] = zeta_d[4];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double eta_ee_d0 = eta_ee_d[0];
    const double eta_ee_d1 = eta_ee_d[1];
    const double eta_ee_d2 = eta_ee_d[2];
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double m0 = p[0];
    const double m1 = p[1];
    const double l = p[14];
    const double w = 1.0 / (m0 + m1);
    const double k_Q0_00 = c_theta1;
    const double k_Q0_10 = s_theta1;
    const double k_Q1_02 = k_Q0_00*s_theta2;
    const double k_Q1_12 = k_Q0_10*s_theta2;
    const double k_Q1_22 = c_theta2;
    const double k_r1_0 = -(1.0/2.0)*k_Q1_02*l;
    const double k_r1_1 = -(1.0/2.0)*k_Q1_12*l;
    const double k_r1_2 = -(1.0/2.0)*k_Q1_22*l;
    const double k_ee_0 = -k_Q1_02*l;
    const double k_ee_1 = -k_Q1_12*l;
    const double k_ee_2 = -k_Q1_22*l;
    const double t0 = -k_ee_0 + k_r1_0*m1*w;
    const double t1 = c_phi_p*t0;
    const double t2 = -k_ee_2 + k_r1_2*m1*w;
    const double t3 = s_phi_r*s_phi_y;
    const double t4 = c_phi_r*c_phi_y;
    const double t5 = -k_ee_1 + k_r1_1*m1*w;
    eta_qm_d[2] = c_phi_p*c_phi_r*t2 + c_phi_p*s_phi_r*t5 + eta_ee_d2 - s_phi_p*t0;
    const double t6 = c_phi_r*s_phi_y;
    eta_qm_d[0] = c_phi_y*t1 + eta_ee_d0 + t2*(s_phi_p*t4 + t3) + t5*(c_phi_y*s_phi_p*s_phi_r - t6);
    eta_qm_d[1] = eta_ee_d1 + s_phi_y*t1 + t2*(-c_phi_y*s_phi_r + s_phi_p*t6) + t5*(s_phi_p*t3 + t4);
}

/* q'' = M^-1 (tau - h): the joint at the quadrotor CoM by its reaction torque
 * (derive/codegen/structured.py: joint_torque_dynamics).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   tau[8]: generalized forces
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   qdd[8]: vector (output)
 */
static void qrm__fd_terms(const double *q, const double *qd, const double *tau, const double *p, double *qdd)
{
    /* 388 operations after CSE */
    double qrm_ang[5], qrm_sin[5], qrm_cos[5];
    qrm_ang[0] = q[3];
    qrm_ang[1] = q[4];
    qrm_ang[2] = q[5];
    qrm_ang[3] = q[6];
    qrm_ang[4] = q[7];
    qrm__sincos(5, qrm_ang, qrm_sin, qrm_cos);
    const double s_phi_r = qrm_sin[0];
    const double c_phi_r = qrm_cos[0];
    const double s_phi_p = qrm_sin[1];
    const double c_phi_p = qrm_cos[1];
    const double s_phi_y = qrm_sin[2];
    const double c_phi_y = qrm_cos[2];
    const double s_theta1 = qrm_sin[3];
    const double c_theta1 = qrm_cos[3];
    const double s_theta2 = qrm_sin[4];
    const double c_theta2 = qrm_cos[4];
    const double qd3 = qd[3];
    const double qd4 = qd[4];
    const double qd5 = qd[5];
    const double qd6 = qd[6];
    const double qd7 = qd[7];
    const double tau0 = tau[0];
    const double tau1 = tau[1];
    const double tau2 = tau[2];
    const double tau3 = tau[3];
    const double tau4 = tau[4];
    const double tau5 = tau[5];
    const double tau6 = tau[6];
    const double tau7 = tau[7];
    const double m0 = p[0];
    const double m1 = p[1];
    const double I0xx = p[2];
    const double I0yy = p[3];
    const double I0zz = p[4];
    const double I0xy = p[5];
    const double I0xz = p[6];
    const double I0yz = p[7];
    const double I1xx = p[8];
    const double I1yy = p[9];
    const double I1zz = p[10];
    const double I1xy = p[11];
    const double I1xz = p[12];
    const double I1yz = p[13];
    const double l = p[14];
    const double g = p[15];
    const double w = 1.0 / (m0 + m1);
    const double t0 = qd5*s_phi_p;
    const double t1 = qd3 - t0;
    const double k_om_0 = t1;
    const double t2 = c_phi_r*qd4;
    const double t3 = c_phi_p*qd5;
    const double t4 = s_phi_r*t3;
    const double t5 = t2 + t4;
    const double k_om_1 = t5;
    const double t6 = qd4*s_phi_r;
    const double t7 = c_phi_r*t3;
    const double t8 = -t6 + t7;
    const double k_om_2 = t8;
    const double k_Om0_0 = k_om_0;
    const double k_Om0_1 = k_om_1;
    const double k_Om0_2 = k_om_2 + qd6;
    const double k_Q0_01 = -s_theta1;
    const double k_Q0_11 = c_theta1;
    const double k_z1_0 = k_Q0_01;
    const double k_z1_1 = k_Q0_11;
    const double t9 = k_z1_0*qd7;
    const double k_Om1_0 = k_Om0_0 + t9;
    const double t10 = k_z1_1*qd7;
    const double k_Om1_1 = k_Om0_1 + t10;
    const double k_Om1_2 = k_Om0_2;
    const double k_Tr0_0 = (1.0/c_phi_p);
    const double t11 = k_Tr0_0*s_phi_r;
    const double k_Ti_01 = s_phi_p*t11;
    const double t12 = c_phi_r*k_Tr0_0;
    const double k_Ti_02 = s_phi_p*t12;
    const double k_Ti_11 = c_phi_r;
    const double k_Ti_12 = -s_phi_r;
    const double k_Ti_21 = t11;
    const double k_Ti_22 = t12;
    const double t13 = m1*w;
    const double t14 = ((1.0/4.0))*(l*l)*m0*t13;
    const double k_fcAL_00 = I1xx + t14;
    const double k_fcAL_01 = I1xy;
    const double k_fcAL_02 = I1xz;
    const double k_fcAL_11 = I1yy + t14;
    const double k_fcAL_12 = I1yz;
    const double k_fcAL_22 = I1zz;
    const double t15 = c_theta1*k_Om1_0 + k_Om1_1*s_theta1;
    const double k_fcOmL_0 = c_theta2*t15 - k_Om1_2*s_theta2;
    const double k_fcOmL_1 = c_theta1*k_Om1_1 - k_Om1_0*s_theta1;
    const double k_fcOmL_2 = c_theta2*k_Om1_2 + s_theta2*t15;
    const double t16 = c_phi_y*tau1 - s_phi_y*tau0;
    const double t17 = c_phi_y*tau0 + s_phi_y*tau1;
    const double t18 = c_phi_p*tau2 + s_phi_p*t17;
    const double t19 = c_phi_p*t17 - s_phi_p*tau2;
    const double t20 = c_phi_r*t16 + s_phi_r*t18;
    const double k_fceL_0 = c_theta2*(c_theta1*t19 + s_theta1*t20) - s_theta2*(c_phi_r*t18 - s_phi_r*t16);
    const double k_fceL_1 = c_theta1*t20 - s_theta1*t19;
    const double t21 = I0xz*t1 + I0yz*t5 + I0zz*t8;
    const double t22 = I0xy*t1 + I0yy*t5 + I0yz*t8;
    const double k_fcc0_0 = -k_z1_0*tau7 - t21*t5 + t22*t8 + tau3;
    const double t23 = I0xx*t1 + I0xy*t5 + I0xz*t8;
    const double k_fcc0_1 = k_Ti_01*tau3 + k_Ti_11*tau4 + k_Ti_21*tau5 - k_z1_1*tau7 + t1*t21 - t23*t8;
    const double k_fcc0_2 = k_Ti_02*tau3 + k_Ti_12*tau4 + k_Ti_22*tau5 - t1*t22 + t23*t5 - tau6;
    const double t24 = ((1.0/2.0))*l;
    const double t25 = t13*t24;
    const double t26 = k_fcAL_02*k_fcOmL_0 + k_fcAL_12*k_fcOmL_1 + k_fcAL_22*k_fcOmL_2;
    const double t27 = k_fcAL_01*k_fcOmL_0 + k_fcAL_11*k_fcOmL_1 + k_fcAL_12*k_fcOmL_2;
    const double k_fcc1_0 = -k_fcOmL_1*t26 + k_fcOmL_2*t27 - k_fceL_1*t25 - s_theta2*tau6;
    const double t28 = k_fcAL_00*k_fcOmL_0 + k_fcAL_01*k_fcOmL_1 + k_fcAL_02*k_fcOmL_2;
    const double k_fcc1_1 = k_fcOmL_0*t26 - k_fcOmL_2*t28 + k_fceL_0*t25 + tau7;
    const double k_fcc1_2 = c_theta2*tau6 - k_fcOmL_0*t27 + k_fcOmL_1*t28;
    const double k_fcLadj_00 = k_fcAL_11*k_fcAL_22 - (k_fcAL_12*k_fcAL_12);
    const double k_fcLadj_01 = -k_fcAL_01*k_fcAL_22 + k_fcAL_02*k_fcAL_12;
    const double k_fcLadj_02 = k_fcAL_01*k_fcAL_12 - k_fcAL_02*k_fcAL_11;
    const double k_fcLadj_11 = k_fcAL_00*k_fcAL_22 - (k_fcAL_02*k_fcAL_02);
    const double k_fcLadj_12 = -k_fcAL_00*k_fcAL_12 + k_fcAL_01*k_fcAL_02;
    const double k_fcLadj_22 = k_fcAL_00*k_fcAL_11 - (k_fcAL_01*k_fcAL_01);
    const double k_fcLdet_0 = k_fcAL_00*k_fcLadj_00 + k_fcAL_01*k_fcLadj_01 + k_fcAL_02*k_fcLadj_02;
    const double k_fc0adj_00 = I0yy*I0zz - (I0yz*I0yz);
    const double k_fc0adj_01 = -I0xy*I0zz + I0xz*I0yz;
    const double k_fc0adj_02 = I0xy*I0yz - I0xz*I0yy;
    const double k_fc0adj_11 = I0xx*I0zz - (I0xz*I0xz);
    const double k_fc0adj_12 = -I0xx*I0yz + I0xy*I0xz;
    const double k_fc0adj_22 = I0xx*I0yy - (I0xy*I0xy);
    const double k_fc0det_0 = I0xx*k_fc0adj_00 + I0xy*k_fc0adj_01 + I0xz*k_fc0adj_02;
    const double k_fcr0_0 = k_fc0adj_00*k_fcc0_0 + k_fc0adj_01*k_fcc0_1 + k_fc0adj_02*k_fcc0_2;
    const double k_fcr0_1 = k_fc0adj_01*k_fcc0_0 + k_fc0adj_11*k_fcc0_1 + k_fc0adj_12*k_fcc0_2;
    const double k_fcr0_2 = k_fc0adj_02*k_fcc0_0 + k_fc0adj_12*k_fcc0_1 + k_fc0adj_22*k_fcc0_2;
    const double k_fcr1_0 = k_fcLadj_00*k_fcc1_0 + k_fcLadj_01*k_fcc1_1 + k_fcLadj_02*k_fcc1_2;
    const double k_fcr1_1 = k_fcLadj_01*k_fcc1_0 + k_fcLadj_11*k_fcc1_1 + k_fcLadj_12*k_fcc1_2;
    const double k_fcr1_2 = k_fcLadj_02*k_fcc1_0 + k_fcLadj_12*k_fcc1_1 + k_fcLadj_22*k_fcc1_2;
    const double k_fcn00_0 = -k_fc0adj_00*k_z1_1 + k_fc0adj_01*k_z1_0;
    const double k_fcn00_1 = -k_fc0adj_01*k_z1_1 + k_fc0adj_11*k_z1_0;
    const double k_fcn00_2 = -k_fc0adj_02*k_z1_1 + k_fc0adj_12*k_z1_0;
    const double k_fcnL0_0 = -c_theta2*k_fcLadj_00 - k_fcLadj_02*s_theta2;
    const double k_fcnL0_1 = -c_theta2*k_fcLadj_01 - k_fcLadj_12*s_theta2;
    const double k_fcnL0_2 = -c_theta2*k_fcLadj_02 - k_fcLadj_22*s_theta2;
    const double k_fcrel_0 = -k_Om0_2*t10 + k_om_1*qd6;
    const double k_fcrel_1 = k_Om0_2*t9 - k_om_0*qd6;
    const double k_fcrel_2 = qd7*(k_Om0_0*k_z1_1 - k_Om0_1*k_z1_0);
    const double k_fcrK_0 = (1.0/(k_fc0det_0*(-c_theta2*k_fcnL0_0 - k_fcnL0_2*s_theta2) + k_fcLdet_0*(-k_fcn00_0*k_z1_1 + k_fcn00_1*k_z1_0)));
    const double k_fclam_0 = k_fcrK_0*(k_fc0det_0*k_fcLdet_0*(-k_fcrel_0*k_z1_1 + k_fcrel_1*k_z1_0) - k_fc0det_0*(-c_theta2*k_fcr1_0 - k_fcr1_2*s_theta2) + k_fcLdet_0*(-k_fcr0_0*k_z1_1 + k_fcr0_1*k_z1_0));
    const double t29 = (1.0/k_fc0det_0);
    const double k_fce0_0 = t29*(-k_fclam_0*k_fcn00_0 + k_fcr0_0);
    const double k_fce0_1 = t29*(-k_fclam_0*k_fcn00_1 + k_fcr0_1);
    const double k_fce0_2 = t29*(-k_fclam_0*k_fcn00_2 + k_fcr0_2);
    const double t30 = (1.0/k_fcLdet_0);
    const double k_fce1_0 = t30*(k_fclam_0*k_fcnL0_0 + k_fcr1_0);
    const double k_fce1_1 = t30*(k_fclam_0*k_fcnL0_1 + k_fcr1_1);
    qdd[7] = k_fce1_1 - k_z1_0*(k_fce0_0 + k_fcrel_0) - k_z1_1*(k_fce0_1 + k_fcrel_1);
    const double k_fce1_2 = t30*(k_fclam_0*k_fcnL0_2 + k_fcr1_2);
    qdd[6] = c_theta2*k_fce1_2 - k_fce0_2 - k_fce1_0*s_theta2 - k_fcrel_2;
    const double t31 = k_fcOmL_2*t24;
    const double t32 = -k_fcOmL_0*t31 - k_fce1_1*t24;
    const double t33 = (k_fcOmL_0*k_fcOmL_0)*t24 + (k_fcOmL_1*k_fcOmL_1)*t24;
    const double t34 = c_theta2*t33 - s_theta2*t32;
    const double t35 = -k_fcOmL_1*t31 + ((1.0/2.0))*k_fce1_0*l;
    const double t36 = c_theta2*t32 + s_theta2*t33;
    const double t37 = c_theta1*t35 + s_theta1*t36;
    const double t38 = c_phi_r*t37 - s_phi_r*t34;
    const double t39 = c_theta1*t36 - s_theta1*t35;
    const double t40 = c_phi_r*t34 + s_phi_r*t37;
    qdd[2] = -g - t13*(c_phi_p*t40 - s_phi_p*t39) + tau2*w;
    const double t41 = c_phi_p*t39 + s_phi_p*t40;
    qdd[0] = -t13*(c_phi_y*t41 - s_phi_y*t38) + tau0*w;
    qdd[1] = -t13*(c_phi_y*t38 + s_phi_y*t41) + tau1*w;
    const double t42 = k_fce0_2 + qd3*t2 + qd3*t4 + t0*t2;
    const double t43 = k_fce0_1 + qd3*t6 - qd3*t7 + t0*t6;
    qdd[3] = k_Ti_01*t43 + k_Ti_02*t42 + k_fce0_0 + qd4*t3;
    qdd[4] = k_Ti_11*t43 + k_Ti_12*t42;
    qdd[5] = k_Ti_21*t43 + k_Ti_22*t42;
}

/* q'' by the passive decomposition (paper eqs. (16), (20), (22)), as qrm__fd_terms:
 *   locked  m eta_qm'' = tau_L - m g e3,
 *   shape   M_S zeta'' = N^T tau_L + tau_S - C_S zeta' (5 coordinates, solved in body
 *           coordinates as qrm__fd_terms' comment says: derive/codegen/structured.py),
 *   q'' = B nu' + B' nu. */
void qrm_forward_dynamics(const double *q, const double *qd, const double *tau, const double *p, double *qdd)
{
    qrm__fd_terms(q, qd, tau, p, qdd);
}
