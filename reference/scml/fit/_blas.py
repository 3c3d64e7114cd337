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


@lru_cache(maxsize=1)
def _sgemm():
    import scipy.linalg.cython_blas as cython_blas
    capsule = cython_blas.__pyx_capi__["sgemm"]
    ctypes.pythonapi.PyCapsule_GetName.restype = ctypes.c_char_p
    ctypes.pythonapi.PyCapsule_GetName.argtypes = [ctypes.py_object]
    ctypes.pythonapi.PyCapsule_GetPointer.restype = ctypes.c_void_p
    ctypes.pythonapi.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    address = ctypes.pythonapi.PyCapsule_GetPointer(capsule, ctypes.pythonapi.PyCapsule_GetName(capsule))
    return _SGEMM_TYPE(address)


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
    for array in (weights_t, values, out):
        if array.dtype != np.float32 or array.strides[1] != 4 or (array.shape[0] > 1 and array.strides[0] < 4 * array.shape[1]):
            raise ValueError("float32 matrices with contiguous rows are needed")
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
