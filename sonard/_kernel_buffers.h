/* The buffers of sonard's compiled kernels (sonard/extraction/_pscc.c and _laserc.c,
 * sonard/sim/_acousticsc.c, sonard/faults/_faultsc.c):
 * numpy arrays reached through Python's buffer protocol only (no numpy C API), C-contiguous,
 * checked for element size and count, released together on every way out. */
#ifndef SONARD_KERNEL_BUFFERS_H
#define SONARD_KERNEL_BUFFERS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef struct {
    Py_buffer view;
    int held;
} Buf;

static void release(Buf *b, int n) {
    for (int i = 0; i < n; i++) {
        if (b[i].held) {
            PyBuffer_Release(&b[i].view);
            b[i].held = 0;
        }
    }
}

/* Acquire obj's C-contiguous buffer (writable if asked) with elements of `item` bytes and, if
 * count >= 0, exactly `count` of them; None gives an empty buffer when none_ok. */
static int get_buffer(PyObject *obj, Buf *b, Py_ssize_t item, Py_ssize_t count, int writable,
                      int none_ok, const char *name) {
    b->held = 0;
    if (obj == Py_None) {
        if (none_ok) {
            memset(&b->view, 0, sizeof(b->view));
            return 0;
        }
        PyErr_Format(PyExc_TypeError, "%s: None not allowed", name);
        return -1;
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) return -1;
    b->held = 1;
    if (b->view.itemsize != item) {
        PyErr_Format(PyExc_TypeError, "%s: item size %zd, expected %zd", name,
                     b->view.itemsize, item);
        return -1;
    }
    if (count >= 0 && b->view.len != count * item) {
        PyErr_Format(PyExc_ValueError, "%s: %zd elements, expected %zd", name,
                     b->view.len / item, count);
        return -1;
    }
    return 0;
}

#endif
