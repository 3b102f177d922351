/* hmmlearn's scaled E-step (0.3.3): its diagonal Gaussian log-density (stats.py) and its scaled
 * forward-backward (ext/_hmmc.cpp: forward_scaling, backward_scaling, compute_scaling_xi_sum),
 * the latter skipping the transitions that are exactly 0.
 *
 * hmmlearn sums over every pair of states: O(T S^2) a pass. A left-to-right chain has two
 * transitions per state, so at the memory's 26 states 24 of every 26 terms are a product with a
 * zero. Such a term is exactly +0.0 (every factor is finite and non-negative) and adding +0.0 to a
 * non-negative sum leaves its bits unchanged, so summing only the non-zero terms, in hmmlearn's
 * order, gives hmmlearn's results bit for bit at O(T x non-zeros): Baum-Welch fits the same
 * models, only faster. Underflow raises hmmlearn's error, as a ValueError. The GIL is released
 * while a pass runs.
 *
 * The density is numpy's arithmetic done in one pass instead of through (T, S, D) temporaries:
 * the same elementwise operations, and the sum over the D features in numpy's own order (its
 * pairwise summation, below), so each value has numpy's bits.
 */
#include "_buffers.h"
#include <math.h>
#include <stdlib.h>

/* The non-zero entries of an n x n row-major matrix, by row (CSR: columns ascending) and by column
 * (CSC: rows ascending), the orders in which hmmlearn's loops meet them. */
typedef struct {
    Py_ssize_t *row_start, *row_col; /* row i's entries: row_col[row_start[i] .. row_start[i + 1]) */
    Py_ssize_t *col_start, *col_row; /* column j's entries: col_row[col_start[j] .. col_start[j + 1]) */
} Sparsity;

static void sparsity_free(Sparsity *s) {
    free(s->row_start);
    free(s->row_col);
    free(s->col_start);
    free(s->col_row);
}

/* The non-zero entries of each line of a (a row with line_stride n and step 1, a column with
 * line_stride 1 and step n): line i's are index[start[i]] to index[start[i + 1] - 1], in order. */
static void index_nonzero(const double *a, Py_ssize_t n, Py_ssize_t line_stride, Py_ssize_t step,
                          Py_ssize_t *start, Py_ssize_t *index) {
    Py_ssize_t k = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        start[i] = k;
        for (Py_ssize_t j = 0; j < n; j++) {
            if (a[i * line_stride + j * step] != 0.0) {
                index[k++] = j;
            }
        }
    }
    start[n] = k;
}

static int sparsity_of(const double *a, Py_ssize_t n, Sparsity *s) {
    Py_ssize_t nonzero = 0;
    for (Py_ssize_t k = 0; k < n * n; k++) {
        nonzero += a[k] != 0.0;
    }
    s->row_start = malloc((size_t)(n + 1) * sizeof(Py_ssize_t));
    s->col_start = malloc((size_t)(n + 1) * sizeof(Py_ssize_t));
    s->row_col = malloc((size_t)(nonzero + 1) * sizeof(Py_ssize_t));
    s->col_row = malloc((size_t)(nonzero + 1) * sizeof(Py_ssize_t));
    if (!s->row_start || !s->col_start || !s->row_col || !s->col_row) {
        sparsity_free(s);
        return 0;
    }
    index_nonzero(a, n, n, 1, s->row_start, s->row_col);
    index_nonzero(a, n, 1, n, s->col_start, s->col_row);
    return 1;
}

/* numpy's pairwise_sum (umath loops_utils.h) of a[0..n), which np.add.reduce over a contiguous axis
 * adds to its identity 0: plain in order below 8 terms, else eight running sums, and halves above
 * 128 terms. The same grouping gives the same rounding. */
static double numpy_sum(const double *a, Py_ssize_t n) {
    if (n < 8) {
        double res = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            res += a[i];
        }
        return res;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; j++) {
            r[j] = a[j];
        }
        Py_ssize_t i = 8;
        for (; i < n - (n % 8); i += 8) {
            for (int j = 0; j < 8; j++) {
                r[j] += a[i + j];
            }
        }
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) {
            res += a[i];
        }
        return res;
    }
    Py_ssize_t half = n / 2;
    half -= half % 8;
    return numpy_sum(a, half) + numpy_sum(a + half, n - half);
}

/* hmmlearn's _log_multivariate_normal_density_diag: out[t, s] = -0.5 * (base[s] + sum_d (x[t, d] -
 * means[s, d])^2 / covars[s, d]), with base = nf log(2 pi) + sum_d log covars[s, d] computed by the
 * caller (numpy's log) and covars already raised to the smallest normal double. terms: nf doubles. */
static void diag_log_density(const double *x, const double *means, const double *covars, const double *base,
                             Py_ssize_t ns, Py_ssize_t nc, Py_ssize_t nf, double *terms, double *out) {
    for (Py_ssize_t t = 0; t < ns; t++) {
        const double *frame = x + t * nf;
        for (Py_ssize_t s = 0; s < nc; s++) {
            for (Py_ssize_t d = 0; d < nf; d++) {
                double diff = frame[d] - means[s * nf + d];
                terms[d] = diff * diff / covars[s * nf + d];
            }
            out[t * nc + s] = -0.5 * (base[s] + numpy_sum(terms, nf));
        }
    }
}

/* hmmlearn's _compute_posteriors_scaling: out = fwd * bwd, each row divided by its sum (numpy's
 * pairwise sum; a zero sum by 1, as hmmlearn.utils.normalize). */
static void posteriors(const double *fwd, const double *bwd, Py_ssize_t ns, Py_ssize_t nc, double *out) {
    for (Py_ssize_t t = 0; t < ns; t++) {
        double *row = out + t * nc;
        for (Py_ssize_t j = 0; j < nc; j++) {
            row[j] = fwd[t * nc + j] * bwd[t * nc + j];
        }
        double sum = numpy_sum(row, nc);
        if (sum == 0.0) {
            sum = 1.0;
        }
        for (Py_ssize_t j = 0; j < nc; j++) {
            row[j] /= sum;
        }
    }
}

/* forward_scaling: fwd and scaling filled; returns 0, or 1 on underflow (a row summing below
 * 1e-300, hmmlearn's min_sum). */
static int forward(const double *start, const double *a, const double *frame, Py_ssize_t ns, Py_ssize_t nc,
                   const Sparsity *s, double *fwd, double *scaling, double *log_prob) {
    *log_prob = 0.0;
    for (Py_ssize_t t = 0; t < ns; t++) {
        double *row = fwd + t * nc;
        for (Py_ssize_t j = 0; j < nc; j++) {
            if (t == 0) {
                row[j] = start[j] * frame[j];
            } else {
                double sum = 0.0;
                for (Py_ssize_t k = s->col_start[j]; k < s->col_start[j + 1]; k++) {
                    const Py_ssize_t i = s->col_row[k];
                    sum += row[i - nc] * a[i * nc + j];
                }
                row[j] = sum * frame[t * nc + j];
            }
        }
        double sum = 0.0;
        for (Py_ssize_t j = 0; j < nc; j++) {
            sum += row[j];
        }
        if (sum < 1e-300) {
            return 1;
        }
        const double scale = scaling[t] = 1. / sum;
        *log_prob -= log(scale);
        for (Py_ssize_t j = 0; j < nc; j++) {
            row[j] *= scale;
        }
    }
    return 0;
}

static void backward(const double *a, const double *frame, const double *scaling, Py_ssize_t ns, Py_ssize_t nc,
                     const Sparsity *s, double *bwd) {
    for (Py_ssize_t i = 0; i < nc; i++) {
        bwd[(ns - 1) * nc + i] = scaling[ns - 1];
    }
    for (Py_ssize_t t = ns - 2; t >= 0; t--) {
        const double *next = bwd + (t + 1) * nc, *next_frame = frame + (t + 1) * nc;
        for (Py_ssize_t i = 0; i < nc; i++) {
            double sum = 0.0;
            for (Py_ssize_t k = s->row_start[i]; k < s->row_start[i + 1]; k++) {
                const Py_ssize_t j = s->row_col[k];
                sum += a[i * nc + j] * next_frame[j] * next[j];
            }
            bwd[t * nc + i] = sum * scaling[t];
        }
    }
}

static void xi_sum(const double *fwd, const double *a, const double *bwd, const double *frame, Py_ssize_t ns,
                   Py_ssize_t nc, const Sparsity *s, double *out) {
    for (Py_ssize_t k = 0; k < nc * nc; k++) {
        out[k] = 0.0;
    }
    for (Py_ssize_t t = 0; t < ns - 1; t++) {
        for (Py_ssize_t i = 0; i < nc; i++) {
            for (Py_ssize_t k = s->row_start[i]; k < s->row_start[i + 1]; k++) {
                const Py_ssize_t j = s->row_col[k];
                out[i * nc + j] += fwd[t * nc + i] * a[i * nc + j] * frame[(t + 1) * nc + j] * bwd[(t + 1) * nc + j];
            }
        }
    }
}

static int expect(const Py_buffer *view, Py_ssize_t items, const char *name) {
    if (view->len != items * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s has %zd bytes, expected %zd float64", name, view->len, items);
        return 0;
    }
    return 1;
}

/* Checks a call's frame and state counts; on failure an exception is set. */
static int shapes(Py_ssize_t ns, Py_ssize_t nc) {
    if (ns < 1 || nc < 1) {
        PyErr_SetString(PyExc_ValueError, "need at least one frame and one state");
        return 0;
    }
    return 1;
}

static PyObject *py_forward_scaling(PyObject *self, PyObject *args) {
    Py_buffer start, a, frame, fwd, scaling;
    Py_ssize_t ns, nc;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&nn", doubles, &start, doubles, &a, doubles, &frame, writable_doubles,
                          &fwd, writable_doubles, &scaling, &ns, &nc)) {
        return NULL;
    }
    PyObject *result = NULL;
    Sparsity s;
    if (shapes(ns, nc) && expect(&start, nc, "startprob") && expect(&a, nc * nc, "transmat") &&
        expect(&frame, ns * nc, "frameprob") && expect(&fwd, ns * nc, "fwdlattice") &&
        expect(&scaling, ns, "scaling")) {
        if (!sparsity_of(a.buf, nc, &s)) {
            PyErr_NoMemory();
        } else {
            double log_prob;
            int underflow;
            Py_BEGIN_ALLOW_THREADS underflow =
                forward(start.buf, a.buf, frame.buf, ns, nc, &s, fwd.buf, scaling.buf, &log_prob);
            Py_END_ALLOW_THREADS sparsity_free(&s);
            if (underflow) {
                PyErr_SetString(PyExc_ValueError,
                                "forward pass failed with underflow; consider using implementation='log' instead");
            } else {
                result = PyFloat_FromDouble(log_prob);
            }
        }
    }
    PyBuffer_Release(&start);
    PyBuffer_Release(&a);
    PyBuffer_Release(&frame);
    PyBuffer_Release(&fwd);
    PyBuffer_Release(&scaling);
    return result;
}

static PyObject *py_backward_scaling(PyObject *self, PyObject *args) {
    Py_buffer a, frame, scaling, bwd;
    Py_ssize_t ns, nc;
    if (!PyArg_ParseTuple(args, "O&O&O&O&nn", doubles, &a, doubles, &frame, doubles, &scaling, writable_doubles,
                          &bwd, &ns, &nc)) {
        return NULL;
    }
    PyObject *result = NULL;
    Sparsity s;
    if (shapes(ns, nc) && expect(&a, nc * nc, "transmat") && expect(&frame, ns * nc, "frameprob") &&
        expect(&scaling, ns, "scaling") && expect(&bwd, ns * nc, "bwdlattice")) {
        if (!sparsity_of(a.buf, nc, &s)) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS backward(a.buf, frame.buf, scaling.buf, ns, nc, &s, bwd.buf);
            Py_END_ALLOW_THREADS sparsity_free(&s);
            result = Py_NewRef(Py_None);
        }
    }
    PyBuffer_Release(&a);
    PyBuffer_Release(&frame);
    PyBuffer_Release(&scaling);
    PyBuffer_Release(&bwd);
    return result;
}

static PyObject *py_xi_sum(PyObject *self, PyObject *args) {
    Py_buffer fwd, a, bwd, frame, out;
    Py_ssize_t ns, nc;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&nn", doubles, &fwd, doubles, &a, doubles, &bwd, doubles, &frame,
                          writable_doubles, &out, &ns, &nc)) {
        return NULL;
    }
    PyObject *result = NULL;
    Sparsity s;
    if (shapes(ns, nc) && expect(&fwd, ns * nc, "fwdlattice") && expect(&a, nc * nc, "transmat") &&
        expect(&bwd, ns * nc, "bwdlattice") && expect(&frame, ns * nc, "frameprob") && expect(&out, nc * nc, "out")) {
        if (!sparsity_of(a.buf, nc, &s)) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS xi_sum(fwd.buf, a.buf, bwd.buf, frame.buf, ns, nc, &s, out.buf);
            Py_END_ALLOW_THREADS sparsity_free(&s);
            result = Py_NewRef(Py_None);
        }
    }
    PyBuffer_Release(&fwd);
    PyBuffer_Release(&a);
    PyBuffer_Release(&bwd);
    PyBuffer_Release(&frame);
    PyBuffer_Release(&out);
    return result;
}

static PyObject *py_diag_log_density(PyObject *self, PyObject *args) {
    Py_buffer x, means, covars, base, out;
    Py_ssize_t ns, nc, nf;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&nnn", doubles, &x, doubles, &means, doubles, &covars, doubles, &base,
                          writable_doubles, &out, &ns, &nc, &nf)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (shapes(ns, nc) && expect(&x, ns * nf, "X") && expect(&means, nc * nf, "means") &&
        expect(&covars, nc * nf, "covars") && expect(&base, nc, "base") && expect(&out, ns * nc, "out")) {
        double *terms = malloc((size_t)(nf + 1) * sizeof(double));
        if (terms == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS diag_log_density(x.buf, means.buf, covars.buf, base.buf, ns, nc, nf, terms,
                                                    out.buf);
            Py_END_ALLOW_THREADS free(terms);
            result = Py_NewRef(Py_None);
        }
    }
    PyBuffer_Release(&x);
    PyBuffer_Release(&means);
    PyBuffer_Release(&covars);
    PyBuffer_Release(&base);
    PyBuffer_Release(&out);
    return result;
}

static PyObject *py_posteriors(PyObject *self, PyObject *args) {
    Py_buffer fwd, bwd, out;
    Py_ssize_t ns, nc;
    if (!PyArg_ParseTuple(args, "O&O&O&nn", doubles, &fwd, doubles, &bwd, writable_doubles, &out, &ns, &nc)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (shapes(ns, nc) && expect(&fwd, ns * nc, "fwdlattice") && expect(&bwd, ns * nc, "bwdlattice") &&
        expect(&out, ns * nc, "out")) {
        Py_BEGIN_ALLOW_THREADS posteriors(fwd.buf, bwd.buf, ns, nc, out.buf);
        Py_END_ALLOW_THREADS result = Py_NewRef(Py_None);
    }
    PyBuffer_Release(&fwd);
    PyBuffer_Release(&bwd);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"posteriors", py_posteriors, METH_VARARGS,
     "posteriors(fwdlattice, bwdlattice, out, ns, nc)\n"
     "hmmlearn's scaled posteriors: fwdlattice * bwdlattice, rows normalised, into out (ns x nc)."},
    {"diag_log_density", py_diag_log_density, METH_VARARGS,
     "diag_log_density(X, means, covars, base, out, ns, nc, nf)\n"
     "hmmlearn's diagonal Gaussian log-density of X (ns x nf) in each of nc states, into out (ns x nc)."},
    {"forward_scaling", py_forward_scaling, METH_VARARGS,
     "forward_scaling(startprob, transmat, frameprob, fwdlattice, scaling, ns, nc) -> log_prob\n"
     "hmmlearn's scaled forward pass, filling fwdlattice (ns x nc) and scaling (ns); ValueError on underflow."},
    {"backward_scaling", py_backward_scaling, METH_VARARGS,
     "backward_scaling(transmat, frameprob, scaling, bwdlattice, ns, nc)\n"
     "hmmlearn's scaled backward pass, filling bwdlattice (ns x nc)."},
    {"xi_sum", py_xi_sum, METH_VARARGS,
     "xi_sum(fwdlattice, transmat, bwdlattice, frameprob, out, ns, nc)\n"
     "hmmlearn's compute_scaling_xi_sum, into out (nc x nc)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_scaling_kernel",
    "hmmlearn's scaled E-step: its diagonal density, and its forward-backward over non-zero transitions only.", -1,
    methods};

PyMODINIT_FUNC PyInit__scaling_kernel(void) { return PyModule_Create(&module); }
