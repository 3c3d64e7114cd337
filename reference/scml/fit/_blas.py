"""Single-precision matrix products that let other threads run meanwhile.

Why not :func:`scipy.linalg.blas.sgemm`: its wrapper holds the GIL for the
whole product, so two folding threads took turns instead of running on two
cores.  The same BLAS routine, reached through SciPy's Cython BLAS table and
called by :mod:`ctypes` (which releases the GIL around a foreign call), runs
them side by side.
"""
from __future__ import annotations

import ctypes
from functools import lru_cache

import numpy as np

_INT = ctypes.POINTER(ctypes.c_int)
_FLOAT = ctypes.POINTER(ctypes.c_float)
_SGEMM_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_char_p, ctypes.c_char_p, _INT, _INT, _INT, _FLOAT, ctypes.c_void_p,
                               _INT, ctypes.c_void_p, _INT, _FLOAT, ctypes.c_void_p, _INT)


def _routine(name: str):
    """The address of SciPy's BLAS routine ``name`` (its Cython BLAS table: the library SciPy's wrappers call)."""
    import scipy.linalg.cython_blas as cython_blas
    capsule = cython_blas.__pyx_capi__[name]
    ctypes.pythonapi.PyCapsule_GetName.restype = ctypes.c_char_p
    ctypes.pythonapi.PyCapsule_GetName.argtypes = [ctypes.py_object]
    ctypes.pythonapi.PyCapsule_GetPointer.restype = ctypes.c_void_p
    ctypes.pythonapi.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    return ctypes.pythonapi.PyCapsule_GetPointer(capsule, ctypes.pythonapi.PyCapsule_GetName(capsule))


@lru_cache(maxsize=1)
def _sgemm():
    return _SGEMM_TYPE(_routine("sgemm"))


def _check_rows(*arrays: np.ndarray) -> None:
    for array in arrays:
        if array.dtype != np.float32 or array.ndim != 2 or array.strides[1] != 4 or (
                array.shape[0] > 1 and array.strides[0] < 4 * array.shape[1]):
            raise ValueError("float32 matrices with contiguous rows are needed")


def add_weighted_rows(weights: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    """out (M×P) += weights (M×b) @ rows (b×P), in place, without holding the GIL.

    ``weights``: float32 M×b, C-contiguous; ``rows`` and ``out``: float32
    b×P and M×P whose rows are contiguous (they may be the first P values,
    or any P consecutive values, of longer rows).  This is the call
    ``scipy.linalg.blas.sgemm(1, rows.T, weights.T, beta=1, c=out.T,
    overwrite_c=1)`` makes, so the sums are the same bytes.
    """
    terms, inner = weights.shape
    points = rows.shape[1]
    if rows.shape[0] != inner or out.shape != (terms, points) or weights.dtype != np.float32:
        raise ValueError(f"shapes {weights.shape}, {rows.shape}, {out.shape} do not chain")
    if not weights.flags.c_contiguous:
        raise ValueError("C-order weights are needed")
    _check_rows(rows, out)
    if points == 0 or terms == 0:
        return
    # Column-major view: outᵀ (P×M, ld = its row stride) += rowsᵀ (P×b) · weightsᵀ (b×M).
    m, n, k = ctypes.c_int(points), ctypes.c_int(terms), ctypes.c_int(inner)
    lda = ctypes.c_int(rows.strides[0] // 4 if inner > 1 else points)
    ldb = ctypes.c_int(inner)
    ldc = ctypes.c_int(out.strides[0] // 4 if terms > 1 else points)
    one = ctypes.c_float(1.0)
    _sgemm()(b"N", b"N", ctypes.byref(m), ctypes.byref(n), ctypes.byref(k), ctypes.byref(one), rows.ctypes.data,
             ctypes.byref(lda), weights.ctypes.data, ctypes.byref(ldb), ctypes.byref(one), out.ctypes.data,
             ctypes.byref(ldc))


def accumulate_product(weights_t: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """out (P×K, C order) += values (P×J, C order) @ weights_t.T, in place, without holding the GIL.

    ``weights_t`` is float32 K×J in C order (each row one output column's
    weights); ``values`` and ``out`` are float32 C-order matrices whose rows
    may be a slice of a larger C-order array (rows contiguous, unit column
    stride).  Shapes are checked; nothing is copied.
    """
    rows, inner = values.shape
    outputs = weights_t.shape[0]
    if weights_t.shape != (outputs, inner) or out.shape != (rows, outputs):
        raise ValueError(f"shapes {weights_t.shape}, {values.shape}, {out.shape} do not chain")
    _check_rows(weights_t, values, out)
    if rows == 0:
        return
    # Column-major view: outᵀ (K×P, ld = row stride) += (weights_tᵀ)ᵀ (K×J) · valuesᵀ (J×P).
    m, n, k = ctypes.c_int(outputs), ctypes.c_int(rows), ctypes.c_int(inner)
    lda = ctypes.c_int(weights_t.strides[0] // 4 if outputs > 1 else inner)
    ldb = ctypes.c_int(values.strides[0] // 4 if rows > 1 else inner)
    ldc = ctypes.c_int(out.strides[0] // 4 if rows > 1 else outputs)
    one = ctypes.c_float(1.0)
    _sgemm()(b"T", b"N", ctypes.byref(m), ctypes.byref(n), ctypes.byref(k), ctypes.byref(one),
             weights_t.ctypes.data, ctypes.byref(lda), values.ctypes.data, ctypes.byref(ldb), ctypes.byref(one),
             out.ctypes.data, ctypes.byref(ldc))
