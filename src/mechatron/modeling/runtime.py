"""Numba helpers the generated model modules call (:mod:`mechatron.modeling.codegen`).

``sincos`` is the one-design parts' sine and cosine of a coordinate: the 3-DOF kernel's
fdlibm-style :func:`mechatron.plants.serial_parallel_3dof.sincos` for real angles (one argument
reduction for both), ``np.sin``/``np.cos`` for complex ones (complex-step derivatives).
``sincos_lane`` is its branch-free twin for the lane parts, bit for bit equal below ``LANE_LIMIT``.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload

from mechatron.plants.serial_parallel_3dof import LANE_LIMIT, sincos as _sincos_real, sincos_lane

__all__ = ["LANE_LIMIT", "sincos", "sincos_lane"]


def sincos(x):
    """``(sin x, cos x)`` of an angle ``x`` (rad), real or complex (plain Python: numpy)."""
    return np.sin(x), np.cos(x)


@overload(sincos)
def _sincos_overload(x):
    if isinstance(x, types.Complex):
        def complex_sincos(x):
            return np.sin(x), np.cos(x)
        return complex_sincos

    def real_sincos(x):
        return _sincos_real(x)
    return real_sincos
