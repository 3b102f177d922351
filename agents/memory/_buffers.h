/* Argument converters for the memory's kernels (PyArg_ParseTuple's "O&"): each takes a C-contiguous
 * buffer of 8-byte items of one type, so a transposed or strided numpy array, or one of another
 * dtype, is refused instead of being read in the wrong order. The refusal is a TypeError, never
 * a ValueError: fit_hmm takes a ValueError from the scaled pass for underflow and refits in log
 * space, which would hide a caller's mistake. */
#ifndef CIL_MEMORY_BUFFERS_H
#define CIL_MEMORY_BUFFERS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

static int take_buffer(PyObject *obj, Py_buffer *view, int flags, const char *formats, const char *what) {
    if (obj == NULL) { /* PyArg_ParseTuple cleaning up after a later argument failed */
        PyBuffer_Release(view);
        return 1;
    }
    if (PyObject_GetBuffer(obj, view, flags | PyBUF_STRIDES | PyBUF_FORMAT) < 0) {
        return 0;
    }
    const char *format = view->format == NULL ? "B" : view->format;
    if (format[0] == '<' || format[0] == '=' || format[0] == '@') {
        format++;
    }
    if (!PyBuffer_IsContiguous(view, 'C') || view->itemsize != 8 || strlen(format) != 1 ||
        strchr(formats, format[0]) == NULL) {
        PyErr_Format(PyExc_TypeError, "expected a C-contiguous %s array, got format '%s'%s", what, view->format,
                     PyBuffer_IsContiguous(view, 'C') ? "" : ", not C-contiguous");
        PyBuffer_Release(view);
        return 0;
    }
    return Py_CLEANUP_SUPPORTED;
}

static int doubles(PyObject *obj, void *view) { return take_buffer(obj, view, PyBUF_SIMPLE, "d", "float64"); }

static int writable_doubles(PyObject *obj, void *view) {
    return take_buffer(obj, view, PyBUF_WRITABLE, "d", "writable float64");
}

static int int64s(PyObject *obj, void *view) { return take_buffer(obj, view, PyBUF_SIMPLE, "lq", "int64"); }

#endif
