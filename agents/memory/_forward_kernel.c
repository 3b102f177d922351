/* The forward recursion of _forward.py's ModelBank, compiled: log P(x | lambda_m) of one sequence for
 * every model of a flat run of states.
 *
 * numpy's pass works in log space, and each state update costs a logaddexp: a scalar exp and log1p
 * behind a generic ufunc loop. Here each forward variable is held as a mantissa and its own binary
 * exponent, alpha_j = m_j * 2^e_j, m_j in [0.5, 1) and e_j an integer held in a double (exact far
 * beyond the range met: see LOG_DENSITY_LIMIT); a zero is m = 0, e = -inf. Transitions are then
 * products and sums of plain doubles, aligned by exact powers of two, and the one transcendental,
 * exp, is an inline polynomial of a reduced argument. Every state keeps its own exponent, so, as in
 * log space, a path thousands of nats behind the best is kept to full precision and nothing
 * underflows however long or unlikely the sequence (a model-wide scale factor, hmmlearn's
 * "scaling", drops such paths). Results agree with the log-space pass to rounding (tests check
 * 1e-12 relative). Every update is selects, not branches, so that which way a state goes, which is
 * data, costs no misprediction, and a left-to-right chain's interior is one loop the compiler
 * vectorises. The GIL is released while it runs: the memory agent scores on worker threads.
 */
#include "_buffers.h"
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ln 2 in two parts (fdlibm's): k * LN2_HI is exact for the exponents met here, so lb - k ln 2
 * keeps lb's precision. */
#define LN2_HI 6.93147180369123816490e-01
#define LN2_LO 1.90821492927058770002e-10
/* Adding 1.5 * 2^52 and taking it away rounds a double below 2^51 to the nearest integer. */
#define ROUNDER 6755399441055744.0
/* 2^52: a double whose low mantissa bits then hold a small non-negative integer. */
#define TWO_52 4503599627370496.0
/* Emission log-densities beyond this magnitude (or NaN) are left to numpy's log-space pass. Below
 * it, exponents of a sequence of up to a million frames stay under 2^53, where doubles hold
 * integers exactly. */
#define LOG_DENSITY_LIMIT 1e9
/* Two terms whose exponents differ by more than this: the smaller is under half an ulp of the
 * larger and cannot change their sum (terms are mantissas in [0.25, 1), partial sums below 2^7). */
#define NEGLIGIBLE 64.0

static inline uint64_t bits_of(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline double double_of(uint64_t u) {
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* 2^n for an integer n <= 0, exactly; 0 below -NEGLIGIBLE or for NaN (the gap of two zeros). */
static inline double scale(double n) {
    const double clamped = n >= -NEGLIGIBLE ? n : 0.0;
    const double power = double_of(bits_of(clamped + (1023.0 + TWO_52)) << 52);
    return n >= -NEGLIGIBLE ? power : 0.0;
}

/* The mantissa in [0.5, 1) of x (normal or 0), adding its binary exponent to e (-inf for 0). */
static inline double normalised(double x, double *e) {
    const uint64_t u = bits_of(x);
    const double field = double_of((u >> 52) | bits_of(TWO_52)) - TWO_52;
    *e = x != 0.0 ? *e + (field - 1022.0) : -INFINITY;
    return x != 0.0 ? double_of((u & 0x800fffffffffffffULL) | (1022ULL << 52)) : 0.0;
}

/* (m, e) + (v, f): both scaled to the larger exponent, which the sum keeps. */
static inline double combine(double m, double *e, double v, double f) {
    const double top = *e > f ? *e : f;
    const double sum = m * scale(*e - top) + v * scale(f - top);
    *e = top;
    return sum;
}

/* exp(r) for |r| <= ln 2 / 2 by its Taylor series to r^13 (truncation under 4e-18 relative) in
 * Estrin's form: a few ulp, like libm, but inline, with a dependency chain of six steps. */
static inline double small_exp(double r) {
    const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    const double q0 = 1.0 + r, q1 = 1.0 / 2 + r * (1.0 / 6), q2 = 1.0 / 24 + r * (1.0 / 120),
                 q3 = 1.0 / 720 + r * (1.0 / 5040), q4 = 1.0 / 40320 + r * (1.0 / 362880),
                 q5 = 1.0 / 3628800 + r * (1.0 / 39916800), q6 = 1.0 / 479001600 + r * (1.0 / 6227020800);
    const double s0 = q0 + q1 * r2, s1 = q2 + q3 * r2, s2 = q4 + q5 * r2;
    return (s0 + s1 * r4) + (s2 + q6 * r4) * r8;
}

/* acc * 2^acc_e times the emission exp(lb), |lb| < LOG_DENSITY_LIMIT: the product's mantissa, its
 * exponent into *e. */
static inline double emit(double acc, double acc_e, double lb, double *e) {
    const double k = (lb * M_LOG2E + ROUNDER) - ROUNDER;
    const double b = small_exp((lb - k * LN2_HI) - k * LN2_LO); /* in [0.7, 1.42] */
    *e = acc_e + k;
    return normalised(acc * b, e);
}

/* State j's update over any set of bands, with bounds checks: chain edges and ergodic banks. */
static inline void update(Py_ssize_t j, Py_ssize_t n_states, const double *m, const double *e, const double *band_m,
                          const double *band_e, const int64_t *offsets, Py_ssize_t n_bands, double lb,
                          double *next_m, double *next_e) {
    double acc = 0.0, acc_e = -INFINITY;
    for (Py_ssize_t b = 0; b < n_bands; b++) {
        const Py_ssize_t i = j - (Py_ssize_t)offsets[b];
        if (i >= 0 && i < n_states) {
            acc = combine(acc, &acc_e, m[i] * band_m[b * n_states + i], e[i] + band_e[b * n_states + i]);
        }
    }
    next_m[j] = emit(acc, acc_e, lb, &next_e[j]);
}

/* One frame of a left-to-right chain's states 1..n-1 (the self-loop band, then the step from the
 * previous state): every one has both terms, so the loop has no bounds checks and vectorises, in
 * 4 lanes where the CPU has AVX2 (chosen when the module loads), else in SSE2's 2. No FMA
 * (-ffp-contract=off), so both give the same bits. */
#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target_clones("avx2", "default")))
#endif
static void chain_frame(Py_ssize_t n_states, const double *restrict m, const double *restrict e,
                        const double *restrict stay_m, const double *restrict stay_e, const double *restrict step_m,
                        const double *restrict step_e, const double *restrict frame, double *restrict next_m,
                        double *restrict next_e) {
    for (Py_ssize_t j = 1; j < n_states; j++) {
        double acc_e = e[j] + stay_e[j];
        const double acc = combine(m[j] * stay_m[j], &acc_e, m[j - 1] * step_m[j - 1], e[j - 1] + step_e[j - 1]);
        double out_e;
        next_m[j] = emit(acc, acc_e, frame[j], &out_e);
        next_e[j] = out_e;
    }
}

/* alpha_t(j) = sum over bands b of alpha_{t-1}(j - k_b) A_b(j - k_b), times b_t(j); then, per model m,
 * log of the sum of alpha_T over the states that may end a sequence, ends[m]..bounds[m + 1] - 1 (all
 * of them when ends[m] = bounds[m]; a left-to-right chain's last one alone when bounds[m + 1] - 1).
 * Start probabilities and bands come as mantissas in [0.5, 1) and exponents (-inf for 0); band b
 * holds A[i, i + k_b] per source state i, 0 where i + k_b leaves i's chain, so every term of a sum
 * is a product of two mantissas, in [0.25, 1).
 * Returns 0, or 1 (out untouched) if a log-density is out of range. */
static int forward(const double *log_b, Py_ssize_t n_frames, Py_ssize_t n_states, const double *start_m,
                   const double *start_e, const double *band_m, const double *band_e, const int64_t *offsets,
                   Py_ssize_t n_bands, const int64_t *bounds, const int64_t *ends, Py_ssize_t n_models, double *out,
                   double *m, double *e, double *next_m, double *next_e) {
    for (Py_ssize_t k = 0; k < n_frames * n_states; k++) {
        if (!(fabs(log_b[k]) < LOG_DENSITY_LIMIT)) {
            return 1;
        }
    }
    for (Py_ssize_t j = 0; j < n_states; j++) {
        m[j] = emit(start_m[j], start_e[j], log_b[j], &e[j]);
    }
    /* The self-loop and the step to the next state only: every state but the first has both. */
    const int chain = n_bands == 2 && offsets[0] == 0 && offsets[1] == 1;
    for (Py_ssize_t t = 1; t < n_frames; t++) {
        const double *frame = log_b + t * n_states;
        if (chain) {
            update(0, n_states, m, e, band_m, band_e, offsets, n_bands, frame[0], next_m, next_e);
            chain_frame(n_states, m, e, band_m, band_e, band_m + n_states, band_e + n_states, frame, next_m, next_e);
        } else {
            for (Py_ssize_t j = 0; j < n_states; j++) {
                update(j, n_states, m, e, band_m, band_e, offsets, n_bands, frame[j], next_m, next_e);
            }
        }
        double *swap = m;
        m = next_m;
        next_m = swap;
        swap = e;
        e = next_e;
        next_e = swap;
    }
    for (Py_ssize_t model = 0; model < n_models; model++) {
        double total = 0.0, total_e = -INFINITY;
        for (Py_ssize_t s = ends[model]; s < bounds[model + 1]; s++) {
            total = combine(total, &total_e, m[s], e[s]);
        }
        out[model] = total == 0.0 ? -INFINITY : log(total) + total_e * M_LN2;
    }
    return 0;
}

static int expect(const Py_buffer *view, Py_ssize_t items, const char *name) {
    if (view->len != items * 8) {
        PyErr_Format(PyExc_ValueError, "forward: %s has %zd bytes, expected %zd items of 8", name, view->len, items);
        return 0;
    }
    return 1;
}

static PyObject *py_forward(PyObject *self, PyObject *args) {
    Py_buffer log_b, start_m, start_e, band_m, band_e, offsets, bounds, ends, out;
    Py_ssize_t n_frames, n_states, n_bands, n_models;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&nnnn", doubles, &log_b, doubles, &start_m, doubles, &start_e,
                          doubles, &band_m, doubles, &band_e, int64s, &offsets, int64s, &bounds, int64s, &ends,
                          writable_doubles, &out, &n_frames, &n_states, &n_bands, &n_models)) {
        return NULL;
    }
    PyObject *result = NULL;
    double *work = NULL;
    if (n_frames < 1 || n_states < 1 || n_models < 1 || n_bands < 0) {
        PyErr_SetString(PyExc_ValueError, "forward: needs at least one frame, state and model");
    } else if (expect(&log_b, n_frames * n_states, "log_b") && expect(&start_m, n_states, "start_m") &&
               expect(&start_e, n_states, "start_e") && expect(&band_m, n_bands * n_states, "band_m") &&
               expect(&band_e, n_bands * n_states, "band_e") && expect(&offsets, n_bands, "offsets") &&
               expect(&bounds, n_models + 1, "bounds") && expect(&ends, n_models, "ends") &&
               expect(&out, n_models, "out")) {
        const int64_t *edge = bounds.buf, *end = ends.buf;
        int rising = edge[0] == 0 && edge[n_models] == n_states;
        for (Py_ssize_t k = 0; rising && k < n_models; k++) {
            rising = edge[k] < edge[k + 1] && edge[k] <= end[k] && end[k] < edge[k + 1];
        }
        work = rising ? malloc(4 * (size_t)n_states * sizeof(double)) : NULL;
        if (!rising) {
            PyErr_SetString(PyExc_ValueError, "forward: bounds must rise strictly from 0 to the state count, and "
                                              "each model's first end state lie within its states");
        } else if (work == NULL) {
            PyErr_NoMemory();
        } else {
            int bad;
            Py_BEGIN_ALLOW_THREADS bad = forward(log_b.buf, n_frames, n_states, start_m.buf, start_e.buf, band_m.buf,
                                                 band_e.buf, offsets.buf, n_bands, edge, end, n_models, out.buf, work,
                                                 work + n_states, work + 2 * n_states, work + 3 * n_states);
            Py_END_ALLOW_THREADS result = PyBool_FromLong(!bad);
        }
    }
    free(work);
    PyBuffer_Release(&log_b);
    PyBuffer_Release(&start_m);
    PyBuffer_Release(&start_e);
    PyBuffer_Release(&band_m);
    PyBuffer_Release(&band_e);
    PyBuffer_Release(&offsets);
    PyBuffer_Release(&bounds);
    PyBuffer_Release(&ends);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"forward", py_forward, METH_VARARGS,
     "forward(log_b, start_m, start_e, band_m, band_e, offsets, bounds, ends, out, n_frames, n_states,\n"
     "        n_bands, n_models)\n"
     "Each model's log-likelihood of one sequence, written into out; False (out untouched) when a\n"
     "log-density is NaN or beyond 1e9 in magnitude. log_b: log emission densities (n_frames x\n"
     "n_states); start and band b's A[i, i + offsets[b]] per state i (n_bands x n_states) as mantissas\n"
     "in [0.5, 1) and integer exponents, -inf for 0; bounds: model m owns states bounds[m]:bounds[m + 1];\n"
     "ends: its states ends[m]:bounds[m + 1] may end the sequence.\n"
     "C-contiguous buffers: float64, offsets and bounds int64."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_forward_kernel",
                                    "The compiled forward recursion of ModelBank (see _forward.py).", -1, methods};

PyMODINIT_FUNC PyInit__forward_kernel(void) { return PyModule_Create(&module); }
