/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_model.h.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* Dynamics of the aerial manipulator model 'paper' (quadrotor + 2-joint arm).
 *
 * Pure C99: no heap, no mutable globals, re-entrant.  Inputs are `const double *`,
 * outputs row-major `double *` the caller owns; parameters are passed in as a vector
 * p[16] in the order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g.
 * q = [x y z phi_r phi_p phi_y theta1 theta2]; tau[3:6] are Euler-coordinate forces.
 */
#ifndef QRM_MODEL_H
#define QRM_MODEL_H

#ifdef __cplusplus
extern "C" {
#endif

#define QRM_NQ 8
#define QRM_NP 16
#define QRM_NS 5

/* Number of parameters (QRM_NP). */
int qrm_param_count(void);
/* Name of parameter i (NULL when out of range). */
const char *qrm_param_name(int i);
/* The model file's parameter values, p[QRM_NP]. */
void qrm_default_params(double *p);

/* M(q), eq. (9): the Hessian of the kinetic energy in q'.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M[64]: 8x8 row-major (output)
 */
void qrm_mass_matrix(const double *q, const double *p, double *M);

/* C(q, q') of eq. (9), from the Christoffel symbols of M.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   C[64]: 8x8 row-major (output)
 */
void qrm_coriolis_matrix(const double *q, const double *qd, const double *p, double *C);

/* G(q) = dU/dq, eq. (9), z up.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   G[8]: vector (output)
 */
void qrm_gravity(const double *q, const double *p, double *G);

/* h = C(q, q') q' + G(q), eq. (9).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   h[8]: vector (output)
 */
void qrm_bias(const double *q, const double *qd, const double *p, double *h);

/* M(q) and h = C(q, q') q' + G(q) of eq. (9) together, one CSE over
 * both: the sines, cosines and link frames once (Pinocchio's crba + nonLinearEffects).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M[64]: 8x8 row-major (output)
 *   h[8]: vector (output)
 */
void qrm_mass_matrix_and_bias(const double *q, const double *qd, const double *p, double *M, double *h);

/* N(zeta) = -Mt12 / m, eq. (17).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   N[15]: 3x5 row-major (output)
 */
void qrm_locked_map(const double *zeta, const double *p, double *N);

/* B(zeta) = [[I3, N], [0, I5]], q' = B nu, eq. (20).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   B[64]: 8x8 row-major (output)
 */
void qrm_B(const double *zeta, const double *p, double *B);

/* M_S(zeta) = Mt22 + N^T Mt12, eq. (22).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   M_S[25]: 5x5 row-major (output)
 */
void qrm_shape_mass_matrix(const double *zeta, const double *p, double *M_S);

/* C_S(zeta, zeta'), the Christoffel matrix of M_S, eq. (25).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   zeta_dot[5]: shape velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   C_S[25]: 5x5 row-major (output)
 */
void qrm_shape_coriolis_matrix(const double *zeta, const double *zeta_dot, const double *p, double *C_S);

/* N'(zeta, zeta') zeta' (the B' nu term of q'' = B nu' + B' nu).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   zeta_dot[5]: shape velocities
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   Ndot_zd[3]: vector (output)
 */
void qrm_locked_map_rate(const double *zeta, const double *zeta_dot, const double *p, double *Ndot_zd);

/* R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r), Appendix A.
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   R0[9]: 3x3 row-major (output)
 */
void qrm_attitude(const double *zeta, double *R0);

/* T(Phi): body angular velocity omega_b = T(Phi) Phi', eq. (equ:angu_velocity).
 *   zeta[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   T[9]: 3x3 row-major (output)
 */
void qrm_euler_rate_map(const double *zeta, double *T);

/* eta_qm(q), the system centre of mass, eq. (3).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_qm[3]: vector (output)
 */
void qrm_system_com(const double *q, const double *p, double *eta_qm);

/* eta_ee(q), the end effector (Algorithm 1, line 6).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_ee[3]: vector (output)
 */
void qrm_end_effector(const double *q, const double *p, double *eta_ee);

/* The arm's chain in the inertial frame: [eta0, joint origins 1..2, eta_ee]
 * as columns (drawing the arm; kinematics of Appendix A).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   P[12]: 3x4 row-major (output)
 */
void qrm_chain_points(const double *q, const double *p, double *P);

/* J_ee = d eta_ee / dq.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   J_ee[24]: 3x8 row-major (output)
 */
void qrm_end_effector_jacobian(const double *q, const double *p, double *J_ee);

/* J_qm = d eta_qm / dq.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   J_qm[24]: 3x8 row-major (output)
 */
void qrm_system_com_jacobian(const double *q, const double *p, double *J_qm);

/* Algorithm 1: eta_qm^d = eta_ee^d + (eta_qm - eta_ee)(zeta^d).
 *   eta_ee_d[3]: desired end-effector position
 *   zeta_d[5]: shape variables [phi_r phi_p phi_y theta1 theta2]
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   eta_qm_d[3]: vector (output)
 */
void qrm_com_reference(const double *eta_ee_d, const double *zeta_d, const double *p, double *eta_qm_d);

/* tau = M(q) q'' + C(q, q') q' + G(q), eq. (9), by Newton-Euler in body coordinates
 * (derive/codegen/dynamics_derivatives.py: inverse_dynamics).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   qdd[8]: generalized accelerations
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   tau[8]: vector (output)
 */
void qrm_inverse_dynamics(const double *q, const double *qd, const double *qdd, const double *p, double *tau);

/* d tau / dq and d tau / dq' of eq. (9) (d tau / dq'' = M), by forward-mode differentiation
 * through the structured forms' leaves (derive/codegen/dynamics_derivatives.py).
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   qdd[8]: generalized accelerations
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   dtau_dq[64]: 8x8 row-major (output)
 *   dtau_dqd[64]: 8x8 row-major (output)
 */
void qrm_inverse_dynamics_derivatives(const double *q, const double *qd, const double *qdd, const double *p, double *dtau_dq, double *dtau_dqd);

/* d q''/dq = -M^-1 d tau/dq, d q''/dq' = -M^-1 d tau/dq' at q'' = M^-1 (tau - h), and
 * d q''/d tau = M^-1 = B diag(I3/m, M_S^-1) B^T (eqs. (9), (20), (22)); q'' as fd_terms.
 *   q[8]: generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]
 *   qd[8]: generalized velocities
 *   tau[8]: generalized forces
 *   p[16]: parameters, order m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz l g
 *   dqdd_dq[64]: 8x8 row-major (output)
 *   dqdd_dqd[64]: 8x8 row-major (output)
 *   Minv[64]: 8x8 row-major (output)
 *   qdd[8]: vector (output)
 */
void qrm_forward_dynamics_derivatives(const double *q, const double *qd, const double *tau, const double *p, double *dqdd_dq, double *dqdd_dqd, double *Minv, double *qdd);

/* q'' of M(q) q'' + C(q, q') q' + G(q) = tau, eq. (9), through the passive
 * decomposition (locked system in closed form, then the 5 shape coordinates).
 *   q[QRM_NQ], qd[QRM_NQ], tau[QRM_NQ], p[QRM_NP]; qdd[QRM_NQ] (output) */
void qrm_forward_dynamics(const double *q, const double *qd, const double *tau, const double *p, double *qdd);

#ifdef __cplusplus
}
#endif

#endif /* QRM_MODEL_H */
