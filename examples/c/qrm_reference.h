/* The missions' reference generator in C99 (runtime/references.py, the same operations in
 * the same order): end-effector waypoints joined by rest-to-rest blends (nonic, C^4, the
 * default; or the paper's quintic) or a setpoint, and polynomial shape references (yaw,
 * every joint), each with its time derivatives 0..4, written into the exported
 * controller's qrm_reference_sample.  No heap, no globals; qrm_real as the export's.
 * A setpoint is two equal points (any two times). */
#ifndef QRM_REFERENCE_H
#define QRM_REFERENCE_H

#include "qrm_controller.h"

#define QRM_REF_MAX_COEF 16      /* polynomial coefficients per shape reference, at most */
#define QRM_REF_NONIC 4          /* blend orders (derivatives continuous up to this order) */
#define QRM_REF_QUINTIC 2

typedef struct {
    int n_points;                /* >= 2 */
    const qrm_real *points;      /* n_points x 3, row-major */
    const qrm_real *times;       /* n_points, strictly increasing; hold before the first and after the last */
    int blend_order;             /* QRM_REF_NONIC or QRM_REF_QUINTIC */
} qrm_waypoints;

typedef struct {
    int n_coef;                  /* 1..QRM_REF_MAX_COEF */
    const qrm_real *coef;        /* lowest order first: c0 + c1 t + ... */
} qrm_polynomial;

/* The sample at t: 0, or -1 for a bad argument (sizes, blend order). */
int qrm_reference_fill(const qrm_waypoints *ee, const qrm_polynomial shape[QRM_CTRL_NR], qrm_real t,
                       qrm_reference_sample *out);

#endif
