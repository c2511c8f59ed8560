/* GENERATED FILE -- DO NOT EDIT. Rendered from templates/c99/qrm_pyext.c.jinja
 * by `qrm derive generate` (regenerate: `make derive`).
 * Model file: models/paper.toml
 * Model sha256: 96d3bb4c20275bfbe6fd0183ab14cbfbca773825bc94b4c54aaaa7c0a3105609
 */
/* A minimal CPython extension over qrm_model.c (runtime/model/compiled.py, backend "c").
 *
 * Every method is  fn(out, *inputs) -> None: `out` and the inputs are C-contiguous
 * float64 buffers (numpy arrays); an input holds either one vector or one row per
 * output row (states as rows), so one call evaluates a whole batch.  A function with
 * several outputs (mass_matrix_and_bias: M, h) writes them one after the other into
 * each row of `out`.  Inputs are checked for length and finiteness here, where it
 * costs nanoseconds.
 * Built by runtime/model/cache.py against sysconfig's include directory. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "qrm_model.h"

#define QRM_MAX_IN 4

/* Acquire out + inputs; infer the row count from out; check lengths and finiteness. */
static int qrm_acquire(PyObject *const *args, Py_ssize_t nargs, const char *fn, int nin,
                       const char *const *names, const Py_ssize_t *sizes, Py_ssize_t out_size,
                       Py_buffer *b, Py_ssize_t *rows, Py_ssize_t *stride)
{
    int i, got = 0;
    Py_ssize_t r, j;
    if (nargs != nin + 1) {
        PyErr_Format(PyExc_TypeError, "%s: expected %d arguments (out + inputs), got %zd", fn, nin + 1, nargs);
        return -1;
    }
    for (i = 0; i <= nin; ++i, ++got) {
        const char *name = i ? names[i - 1] : "out";
        int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (i ? 0 : PyBUF_WRITABLE);
        if (PyObject_GetBuffer(args[i], &b[i], flags) < 0)
            goto fail;
        if (b[i].itemsize != 8 || b[i].format == NULL || strcmp(b[i].format, "d") != 0) {
            ++got;
            PyErr_Format(PyExc_TypeError, "%s: %s must be a contiguous float64 array", fn, name);
            goto fail;
        }
    }
    *rows = b[0].len / 8 / out_size;
    if (*rows < 1 || *rows * out_size * 8 != b[0].len) {
        PyErr_Format(PyExc_ValueError, "%s: out has %zd values, expected a multiple of %zd", fn, b[0].len / 8, out_size);
        goto fail;
    }
    for (i = 0; i < nin; ++i) {
        const Py_ssize_t n = b[i + 1].len / 8;
        const double *x = (const double *)b[i + 1].buf;
        if (n == sizes[i])
            stride[i] = 0;
        else if (n == *rows * sizes[i])
            stride[i] = sizes[i];
        else {
            if (*rows == 1)
                PyErr_Format(PyExc_ValueError, "%s: %s has %zd values, expected %zd", fn, names[i], n, sizes[i]);
            else
                PyErr_Format(PyExc_ValueError, "%s: %s has %zd values, expected %zd (or %zd rows of %zd)",
                             fn, names[i], n, sizes[i], *rows, sizes[i]);
            goto fail;
        }
        for (j = 0; j < n; ++j) {
            if (!isfinite(x[j])) {
                PyObject *v = PyFloat_FromDouble(x[j]);
                r = j / sizes[i];
                if (n == sizes[i])
                    PyErr_Format(PyExc_ValueError, "%s: %s[%zd] = %R is not finite (inputs must be finite)",
                                 fn, names[i], j, v);
                else
                    PyErr_Format(PyExc_ValueError, "%s: %s[%zd, %zd] = %R is not finite (inputs must be finite)",
                                 fn, names[i], r, j % sizes[i], v);
                Py_XDECREF(v);
                goto fail;
            }
        }
    }
    return 0;
fail:
    for (i = 0; i < got && i <= nin; ++i)
        PyBuffer_Release(&b[i]);
    return -1;
}

static void qrm_release(Py_buffer *b, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        PyBuffer_Release(&b[i]);
}

static PyObject *py_mass_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "mass_matrix", 2, names, sizes, 64, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_mass_matrix((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 64);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_coriolis_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "coriolis_matrix", 3, names, sizes, 64, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_coriolis_matrix((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 64);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_gravity(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "gravity", 2, names, sizes, 8, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_gravity((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 8);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_bias(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "bias", 3, names, sizes, 8, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_bias((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 8);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_mass_matrix_and_bias(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "mass_matrix_and_bias", 3, names, sizes, 72, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_mass_matrix_and_bias((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 72, out + r * 72 + 64);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_locked_map(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta", "p" };
    static const Py_ssize_t sizes[] = { 5, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "locked_map", 2, names, sizes, 15, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_locked_map((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 15);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_B(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta", "p" };
    static const Py_ssize_t sizes[] = { 5, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "B", 2, names, sizes, 64, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_B((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 64);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_shape_mass_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta", "p" };
    static const Py_ssize_t sizes[] = { 5, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "shape_mass_matrix", 2, names, sizes, 25, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_shape_mass_matrix((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 25);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_shape_coriolis_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta", "zeta_dot", "p" };
    static const Py_ssize_t sizes[] = { 5, 5, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "shape_coriolis_matrix", 3, names, sizes, 25, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_shape_coriolis_matrix((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 25);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_locked_map_rate(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta", "zeta_dot", "p" };
    static const Py_ssize_t sizes[] = { 5, 5, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "locked_map_rate", 3, names, sizes, 3, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_locked_map_rate((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 3);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_attitude(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta" };
    static const Py_ssize_t sizes[] = { 5 };
    Py_buffer b[2];
    Py_ssize_t rows, r, stride[1];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "attitude", 1, names, sizes, 9, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_attitude((const double *)b[1].buf + r * stride[0], out + r * 9);
    qrm_release(b, 2);
    Py_RETURN_NONE;
}

static PyObject *py_euler_rate_map(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "zeta" };
    static const Py_ssize_t sizes[] = { 5 };
    Py_buffer b[2];
    Py_ssize_t rows, r, stride[1];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "euler_rate_map", 1, names, sizes, 9, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_euler_rate_map((const double *)b[1].buf + r * stride[0], out + r * 9);
    qrm_release(b, 2);
    Py_RETURN_NONE;
}

static PyObject *py_system_com(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "system_com", 2, names, sizes, 3, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_system_com((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 3);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_end_effector(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "end_effector", 2, names, sizes, 3, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_end_effector((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 3);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_chain_points(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "chain_points", 2, names, sizes, 12, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_chain_points((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 12);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_end_effector_jacobian(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "end_effector_jacobian", 2, names, sizes, 24, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_end_effector_jacobian((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 24);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_system_com_jacobian(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "p" };
    static const Py_ssize_t sizes[] = { 8, 16 };
    Py_buffer b[3];
    Py_ssize_t rows, r, stride[2];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "system_com_jacobian", 2, names, sizes, 24, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_system_com_jacobian((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], out + r * 24);
    qrm_release(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_com_reference(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "eta_ee_d", "zeta_d", "p" };
    static const Py_ssize_t sizes[] = { 3, 5, 16 };
    Py_buffer b[4];
    Py_ssize_t rows, r, stride[3];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "com_reference", 3, names, sizes, 3, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_com_reference((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], out + r * 3);
    qrm_release(b, 4);
    Py_RETURN_NONE;
}

static PyObject *py_inverse_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "qdd", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 8, 16 };
    Py_buffer b[5];
    Py_ssize_t rows, r, stride[4];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "inverse_dynamics", 4, names, sizes, 8, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_inverse_dynamics((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], (const double *)b[4].buf + r * stride[3], out + r * 8);
    qrm_release(b, 5);
    Py_RETURN_NONE;
}

static PyObject *py_inverse_dynamics_derivatives(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "qdd", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 8, 16 };
    Py_buffer b[5];
    Py_ssize_t rows, r, stride[4];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "inverse_dynamics_derivatives", 4, names, sizes, 128, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_inverse_dynamics_derivatives((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], (const double *)b[4].buf + r * stride[3], out + r * 128, out + r * 128 + 64);
    qrm_release(b, 5);
    Py_RETURN_NONE;
}

static PyObject *py_forward_dynamics_derivatives(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "tau", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 8, 16 };
    Py_buffer b[5];
    Py_ssize_t rows, r, stride[4];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "forward_dynamics_derivatives", 4, names, sizes, 200, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_forward_dynamics_derivatives((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], (const double *)b[4].buf + r * stride[3], out + r * 200, out + r * 200 + 64, out + r * 200 + 128, out + r * 200 + 192);
    qrm_release(b, 5);
    Py_RETURN_NONE;
}

static PyObject *py_forward_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *const names[] = { "q", "qd", "tau", "p" };
    static const Py_ssize_t sizes[] = { 8, 8, 8, 16 };
    Py_buffer b[5];
    Py_ssize_t rows, r, stride[4];
    double *out;
    (void)self;
    if (qrm_acquire(args, nargs, "forward_dynamics", 4, names, sizes, 8, b, &rows, stride) < 0)
        return NULL;
    out = (double *)b[0].buf;
    for (r = 0; r < rows; ++r)
        qrm_forward_dynamics((const double *)b[1].buf + r * stride[0], (const double *)b[2].buf + r * stride[1], (const double *)b[3].buf + r * stride[2], (const double *)b[4].buf + r * stride[3], out + r * 8);
    qrm_release(b, 5);
    Py_RETURN_NONE;
}

static PyObject *py_default_params(PyObject *self, PyObject *unused)
{
    double p[QRM_NP];
    PyObject *t;
    int i;
    (void)self;
    (void)unused;
    qrm_default_params(p);
    t = PyTuple_New(QRM_NP);
    if (t == NULL)
        return NULL;
    for (i = 0; i < QRM_NP; ++i) {
        PyObject *v = PyFloat_FromDouble(p[i]);
        if (v == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, v);
    }
    return t;
}

static PyMethodDef qrm_methods[] = {
    {"mass_matrix", (PyCFunction)(void (*)(void))py_mass_matrix, METH_FASTCALL, "mass_matrix(out, q, p)"},
    {"coriolis_matrix", (PyCFunction)(void (*)(void))py_coriolis_matrix, METH_FASTCALL, "coriolis_matrix(out, q, qd, p)"},
    {"gravity", (PyCFunction)(void (*)(void))py_gravity, METH_FASTCALL, "gravity(out, q, p)"},
    {"bias", (PyCFunction)(void (*)(void))py_bias, METH_FASTCALL, "bias(out, q, qd, p)"},
    {"mass_matrix_and_bias", (PyCFunction)(void (*)(void))py_mass_matrix_and_bias, METH_FASTCALL, "mass_matrix_and_bias(out, q, qd, p)"},
    {"locked_map", (PyCFunction)(void (*)(void))py_locked_map, METH_FASTCALL, "locked_map(out, zeta, p)"},
    {"B", (PyCFunction)(void (*)(void))py_B, METH_FASTCALL, "B(out, zeta, p)"},
    {"shape_mass_matrix", (PyCFunction)(void (*)(void))py_shape_mass_matrix, METH_FASTCALL, "shape_mass_matrix(out, zeta, p)"},
    {"shape_coriolis_matrix", (PyCFunction)(void (*)(void))py_shape_coriolis_matrix, METH_FASTCALL, "shape_coriolis_matrix(out, zeta, zeta_dot, p)"},
    {"locked_map_rate", (PyCFunction)(void (*)(void))py_locked_map_rate, METH_FASTCALL, "locked_map_rate(out, zeta, zeta_dot, p)"},
    {"attitude", (PyCFunction)(void (*)(void))py_attitude, METH_FASTCALL, "attitude(out, zeta)"},
    {"euler_rate_map", (PyCFunction)(void (*)(void))py_euler_rate_map, METH_FASTCALL, "euler_rate_map(out, zeta)"},
    {"system_com", (PyCFunction)(void (*)(void))py_system_com, METH_FASTCALL, "system_com(out, q, p)"},
    {"end_effector", (PyCFunction)(void (*)(void))py_end_effector, METH_FASTCALL, "end_effector(out, q, p)"},
    {"chain_points", (PyCFunction)(void (*)(void))py_chain_points, METH_FASTCALL, "chain_points(out, q, p)"},
    {"end_effector_jacobian", (PyCFunction)(void (*)(void))py_end_effector_jacobian, METH_FASTCALL, "end_effector_jacobian(out, q, p)"},
    {"system_com_jacobian", (PyCFunction)(void (*)(void))py_system_com_jacobian, METH_FASTCALL, "system_com_jacobian(out, q, p)"},
    {"com_reference", (PyCFunction)(void (*)(void))py_com_reference, METH_FASTCALL, "com_reference(out, eta_ee_d, zeta_d, p)"},
    {"inverse_dynamics", (PyCFunction)(void (*)(void))py_inverse_dynamics, METH_FASTCALL, "inverse_dynamics(out, q, qd, qdd, p)"},
    {"inverse_dynamics_derivatives", (PyCFunction)(void (*)(void))py_inverse_dynamics_derivatives, METH_FASTCALL, "inverse_dynamics_derivatives(out, q, qd, qdd, p)"},
    {"forward_dynamics_derivatives", (PyCFunction)(void (*)(void))py_forward_dynamics_derivatives, METH_FASTCALL, "forward_dynamics_derivatives(out, q, qd, tau, p)"},
    {"forward_dynamics", (PyCFunction)(void (*)(void))py_forward_dynamics, METH_FASTCALL, "forward_dynamics(out, q, qd, tau, p)"},
    {"default_params", py_default_params, METH_NOARGS, "the model file's parameter values"},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef qrm_module = {
    PyModuleDef_HEAD_INIT, "qrm_ext", "Generated model functions (see qrm_model.h).", -1, qrm_methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit_qrm_ext(void)
{
    PyObject *m = PyModule_Create(&qrm_module);
    if (m == NULL)
        return NULL;
    /* Same literal as the CasADi module's SIGNATURES / PARAM_NAMES / GEOMETRY (ast.literal_eval). */
    if (PyModule_AddStringConstant(m, "SIGNATURES", "(('mass_matrix', (('q', 8), ('p', 16)), (('M', 8, 8),)), ('coriolis_matrix', (('q', 8), ('qd', 8), ('p', 16)), (('C', 8, 8),)), ('gravity', (('q', 8), ('p', 16)), (('G', 8, 1),)), ('bias', (('q', 8), ('qd', 8), ('p', 16)), (('h', 8, 1),)), ('mass_matrix_and_bias', (('q', 8), ('qd', 8), ('p', 16)), (('M', 8, 8), ('h', 8, 1))), ('locked_map', (('zeta', 5), ('p', 16)), (('N', 3, 5),)), ('B', (('zeta', 5), ('p', 16)), (('B', 8, 8),)), ('shape_mass_matrix', (('zeta', 5), ('p', 16)), (('M_S', 5, 5),)), ('shape_coriolis_matrix', (('zeta', 5), ('zeta_dot', 5), ('p', 16)), (('C_S', 5, 5),)), ('locked_map_rate', (('zeta', 5), ('zeta_dot', 5), ('p', 16)), (('Ndot_zd', 3, 1),)), ('attitude', (('zeta', 5),), (('R0', 3, 3),)), ('euler_rate_map', (('zeta', 5),), (('T', 3, 3),)), ('system_com', (('q', 8), ('p', 16)), (('eta_qm', 3, 1),)), ('end_effector', (('q', 8), ('p', 16)), (('eta_ee', 3, 1),)), ('chain_points', (('q', 8), ('p', 16)), (('P', 3, 4),)), ('end_effector_jacobian', (('q', 8), ('p', 16)), (('J_ee', 3, 8),)), ('system_com_jacobian', (('q', 8), ('p', 16)), (('J_qm', 3, 8),)), ('com_reference', (('eta_ee_d', 3), ('zeta_d', 5), ('p', 16)), (('eta_qm_d', 3, 1),)), ('inverse_dynamics', (('q', 8), ('qd', 8), ('qdd', 8), ('p', 16)), (('tau', 8, 1),)), ('inverse_dynamics_derivatives', (('q', 8), ('qd', 8), ('qdd', 8), ('p', 16)), (('dtau_dq', 8, 8), ('dtau_dqd', 8, 8))), ('forward_dynamics_derivatives', (('q', 8), ('qd', 8), ('tau', 8), ('p', 16)), (('dqdd_dq', 8, 8), ('dqdd_dqd', 8, 8), ('Minv', 8, 8), ('qdd', 8, 1))), ('forward_dynamics', (('q', 8), ('qd', 8), ('tau', 8), ('p', 16)), (('qdd', 8, 1),)))") < 0
        || PyModule_AddStringConstant(m, "PARAM_NAMES", "('m0', 'm1', 'I0xx', 'I0yy', 'I0zz', 'I0xy', 'I0xz', 'I0yz', 'I1xx', 'I1yy', 'I1zz', 'I1xy', 'I1xz', 'I1yz', 'l', 'g')") < 0
        || PyModule_AddStringConstant(m, "GEOMETRY", "{'mount': (0.0, 0.0, 0.0), 'origins': ((0.0, 0.0, 0.0),), 'coms': ((0.0, 0.0, -0.5),), 'end_effector': (0.0, 0.0, -1.0), 'axes': ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), 'links_on': (1,)}") < 0
        || PyModule_AddStringConstant(m, "LAYOUT", "{'name': 'paper', 'nq': 8, 'ns': 5, 'coordinate_names': ['x', 'y', 'z', 'phi_r', 'phi_p', 'phi_y', 'theta1', 'theta2'], 'joint_names': ['theta1', 'theta2'], 'param_names': ['m0', 'm1', 'I0xx', 'I0yy', 'I0zz', 'I0xy', 'I0xz', 'I0yz', 'I1xx', 'I1yy', 'I1zz', 'I1xy', 'I1xz', 'I1yz', 'l', 'g'], 'param_index': {'m0': 0, 'm1': 1, 'I0xx': 2, 'I0yy': 3, 'I0zz': 4, 'I0xy': 5, 'I0xz': 6, 'I0yz': 7, 'I1xx': 8, 'I1yy': 9, 'I1zz': 10, 'I1xy': 11, 'I1xz': 12, 'I1yz': 13, 'l': 14, 'g': 15}}") < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
