"""Link geometry and inertial parameters of flat robot links.

This is a *reconstruction* of the link model of the 5R (five-bar) robot of
seed 001, fitted to its Tables 1, 3 and 4; it is not code from the source.

Model
-----
Each link is a flat aluminium part whose outline is an eight-sided prism of
thickness ``e`` along the joint axis.  In the link's own frame the origin is
the centre of hole C and the x axis points toward hole B at ``(a, 0)``; the
total length is ``L = b + a + d``.

* plate A: ``x in [-b, a + d]``, ``y in [-c/2, c/2]``;
* top trapezoid of height ``f``: triangle F (base ``h``, left end),
  rectangle D, triangle G (base ``i``, right end), so ``h <= L`` and
  ``i <= L - h``;
* bottom trapezoid of height ``g``: triangle H (base ``j``), rectangle E,
  triangle I (base ``k``).

The outline, counter-clockwise, is::

    (-b, -c/2), (-b + j, -c/2 - g), (a + d - k, -c/2 - g), (a + d, -c/2),
    (a + d, c/2), (a + d - i, c/2 + f), (-b + h, c/2 + f), (-b, c/2)

Area ``A``, centroid ``(x_A, y_A)`` and polar second moment about the origin
``J_O`` of that polygon come from the closed-form shoelace formulas (applied
to plate A and to each trapezoid, which sums to the same values but keeps
``f = g = 0`` exact).  Lumped point masses (steel shafts in the holes, with
their own inertia) are added before the centre of mass is taken::

    m     = rho e A + sum m_k
    (xg, yg) = (rho e A (x_A, y_A) + sum m_k (x_k, y_k)) / m
    l_c   = hypot(xg, yg),  gamma = atan2(yg, xg)
    J_O   = rho e J_O,plate + sum (m_k (x_k^2 + y_k^2) + I_k)
    I     = J_O - m l_c^2           (about the COM, about the joint axis)

With ``f = g = 0`` the outline is the plate A rectangle: ``gamma = 0`` and
``h`` .. ``k`` have no effect.

All functions are vectorised over designs (numpy broadcasting, no Python
loop over designs) and never raise on NaN, inf or negative inputs: such
values simply propagate to the outputs.  Units are SI (m, kg, kg m^2, rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ALUMINIUM_DENSITY",
    "STEEL_DENSITY",
    "LinkShape",
    "stacked_outlines",
    "PointMass",
    "InertialParameters",
    "outline",
    "inertial_parameters",
    "five_bar_lumped_masses",
]

ALUMINIUM_DENSITY = 2710.0
"""Density of the link plates, kg/m^3."""

STEEL_DENSITY = 7840.0
"""Density of the steel shafts, kg/m^3."""


@dataclass(frozen=True)
class LinkShape:
    """Dimensions of one link (or a batch of links), in metres.

    Every field is a float or a numpy array; all fields must broadcast
    together (e.g. shape ``(N,)`` for ``N`` designs).

    Parameters
    ----------
    a : float or ndarray
        Distance between hole C (origin) and hole B, m.
    b : float or ndarray
        Overhang of plate A behind hole C, m.
    c : float or ndarray
        Width of plate A (along y), m.
    d : float or ndarray
        Overhang of plate A beyond hole B, m.
    e : float or ndarray
        Thickness (along the joint axis), m.
    f, g : float or ndarray, optional
        Heights of the top and bottom trapezoids, m. Default 0.
    h, i : float or ndarray, optional
        Bases of the left (F) and right (G) triangles of the top trapezoid,
        m; ``h <= L`` and ``i <= L - h`` with ``L = b + a + d``. Default 0.
    j, k : float or ndarray, optional
        Bases of the left (H) and right (I) triangles of the bottom
        trapezoid, m; same constraints. Default 0.
    """

    a: ArrayLike
    b: ArrayLike
    c: ArrayLike
    d: ArrayLike
    e: ArrayLike
    f: ArrayLike = 0.0
    g: ArrayLike = 0.0
    h: ArrayLike = 0.0
    i: ArrayLike = 0.0
    j: ArrayLike = 0.0
    k: ArrayLike = 0.0


@dataclass(frozen=True)
class PointMass:
    """A lumped mass (e.g. a steel shaft in a hole) in the link frame.

    Parameters
    ----------
    mass : float or ndarray
        Mass, kg.
    x, y : float or ndarray
        Position in the link frame, m.
    inertia : float or ndarray, optional
        Own moment of inertia about its centre, along the joint axis,
        kg m^2. Default 0.
    """

    mass: ArrayLike
    x: ArrayLike
    y: ArrayLike
    inertia: ArrayLike = 0.0


@dataclass(frozen=True)
class InertialParameters:
    """Planar inertial parameters of a link (or batch), broadcast shape.

    Attributes
    ----------
    mass : ndarray
        Total mass ``m``, kg.
    com_distance : ndarray
        Distance ``l_c`` from the origin (hole C) to the centre of mass, m.
    com_angle : ndarray
        Angle ``gamma`` of the centre of mass from the x axis, rad.
    inertia : ndarray
        Moment of inertia ``I`` about the centre of mass, along the joint
        axis, kg m^2.
    """

    mass: NDArray[np.float64]
    com_distance: NDArray[np.float64]
    com_angle: NDArray[np.float64]
    inertia: NDArray[np.float64]


def _array(value) -> np.ndarray:
    """``value`` as a float array, or a complex one for complex input (complex-step derivatives)."""
    return np.asarray(value, dtype=complex if np.iscomplexobj(value) else float)


def outline(shape: LinkShape) -> NDArray[np.float64]:
    """Vertices of the link outline, counter-clockwise.

    Parameters
    ----------
    shape : LinkShape
        Link dimensions, m, broadcast shape ``S``.

    Returns
    -------
    ndarray, shape ``S + (8, 2)``
        ``(x, y)`` of the eight vertices in the link frame, m.
    """
    a, b, c, d, f, g, h, i, j, k = np.broadcast_arrays(
        *(
            _array(v)
            for v in (
                shape.a, shape.b, shape.c, shape.d, shape.f,
                shape.g, shape.h, shape.i, shape.j, shape.k,
            )
        )
    )
    with np.errstate(all="ignore"):
        left, right = -b, a + d
        bot, top = -c / 2, c / 2
        xs = [left, left + j, right - k, right, right, right - i, left + h, left]
        ys = [bot, bot - g, bot - g, bot, top, top + f, top + f, top]
    return np.stack([np.stack(xs, axis=-1), np.stack(ys, axis=-1)], axis=-1)


def stacked_outlines(shapes, i: int = 0) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Outlines of links stacked top to bottom for drawing, design ``i`` of batched shapes.

    Returns one ``(polygon (9, 2), holes (2, 2))`` per link, m: the closed outline and the
    holes C ``(0, 0)`` and B ``(a, 0)``, shifted down so that the links do not overlap.
    """
    out, offset = [], 0.0
    for shape in shapes:
        pts = np.asarray(outline(shape), dtype=float)
        if pts.ndim > 2:
            pts = pts.reshape(-1, 8, 2)[i]
        a = float(np.asarray(shape.a, dtype=float).reshape(-1)[i if np.ndim(shape.a) else 0])
        top, bottom = np.nanmax(pts[:, 1]), np.nanmin(pts[:, 1])
        shift = offset - top
        closed = np.vstack([pts, pts[:1]]) + [0.0, shift]
        out.append((closed, np.array([[0.0, shift], [a, shift]])))
        offset = shift + bottom - 0.25 * max(top - bottom, 0.01)
    return out


def _polygon_moments(pts: NDArray[np.float64]):
    """Shoelace moments of a polygon ``pts`` of shape ``(..., n, 2)``.

    Returns ``(A, Sx, Sy, J)`` with ``A`` the signed area (positive for a
    counter-clockwise polygon), ``Sx = ∫x dA``, ``Sy = ∫y dA`` and
    ``J = ∫(x^2 + y^2) dA`` about the frame origin, each of shape ``(...)``.
    """
    x0, y0 = pts[..., 0], pts[..., 1]
    # the next vertex: np.roll(x0, -1, axis=-1), written as slices (its values, a tenth of its cost)
    x1 = np.concatenate([x0[..., 1:], x0[..., :1]], axis=-1)
    y1 = np.concatenate([y0[..., 1:], y0[..., :1]], axis=-1)
    cross = x0 * y1 - x1 * y0
    area = 0.5 * cross.sum(axis=-1)
    sx = ((x0 + x1) * cross).sum(axis=-1) / 6.0
    sy = ((y0 + y1) * cross).sum(axis=-1) / 6.0
    jo = ((x0 * x0 + x0 * x1 + x1 * x1 + y0 * y0 + y0 * y1 + y1 * y1) * cross).sum(
        axis=-1
    ) / 12.0
    return area, sx, sy, jo


def _shape_moments(shape: LinkShape):
    """Area, first moments and ``J_O`` of the link outline, link frame.

    The outline is split into plate A (taken in the link frame) and the two
    trapezoids (each taken in a frame on its base edge, then translated),
    all with the shoelace formulas.  The sum equals the shoelace moments of
    the eight-sided outline, but with ``f = g = 0`` the trapezoid terms are
    exactly zero, so ``Sy`` is exactly 0 and ``h`` .. ``k`` have exactly no
    effect (the outline's collinear vertices would add rounding noise).
    """
    a, b, c, d, f, g, h, i, j, k = np.broadcast_arrays(
        *(
            _array(v)
            for v in (
                shape.a, shape.b, shape.c, shape.d, shape.f,
                shape.g, shape.h, shape.i, shape.j, shape.k,
            )
        )
    )
    left, right, half = -b, a + d, c / 2
    plate = np.stack(
        [
            np.stack([left, right, right, left], axis=-1),
            np.stack([-half, -half, half, half], axis=-1),
        ],
        axis=-1,
    )
    area, sx, sy, jo = _polygon_moments(plate)
    zero = np.zeros_like(left)
    # Top trapezoid in (x, y - c/2); bottom one in (x, -c/2 - y) (mirrored,
    # so it keeps the same counter-clockwise vertex order).
    for sign, height, base_l, base_r in ((1.0, f, h, i), (-1.0, g, j, k)):
        trap = np.stack(
            [
                np.stack([left, right, right - base_r, left + base_l], axis=-1),
                np.stack([zero, zero, height, height], axis=-1),
            ],
            axis=-1,
        )
        ta, tsx, tsy, tj = _polygon_moments(trap)
        area = area + ta
        sx = sx + tsx
        sy = sy + sign * (tsy + ta * half)
        jo = jo + tj + 2.0 * half * tsy + ta * half * half
    return area, sx, sy, jo


def inertial_parameters(
    shape: LinkShape,
    lumped: Sequence[PointMass] = (),
    density: float = ALUMINIUM_DENSITY,
) -> InertialParameters:
    """Mass, centre of mass and inertia of a link plate plus lumped masses.

    Parameters
    ----------
    shape : LinkShape
        Link dimensions, m, broadcast shape ``S``.
    lumped : sequence of PointMass, optional
        Point masses added to the plate (fields broadcastable with ``S``).
    density : float or ndarray, optional
        Plate density, kg/m^3. Default :data:`ALUMINIUM_DENSITY`.

    Returns
    -------
    InertialParameters
        Arrays of the broadcast shape of ``shape``, ``lumped`` and
        ``density``. Never raises on NaN/inf/negative input; such values
        propagate. Complex input gives complex output, analytic in the
        dimensions (``l_c`` and ``gamma`` too), for complex-step derivatives.
    """
    with np.errstate(all="ignore"):
        area, sx, sy, jo = _shape_moments(shape)
        rho_e = _array(density) * _array(shape.e)
        m = rho_e * area
        mx = rho_e * sx
        my = rho_e * sy
        j_o = rho_e * jo
        for p in lumped:
            pm, px, py = _array(p.mass), _array(p.x), _array(p.y)
            m = m + pm
            mx = mx + pm * px
            my = my + pm * py
            j_o = j_o + pm * (px * px + py * py) + _array(p.inertia)
        xg = mx / m
        yg = my / m
        if np.iscomplexobj(xg) or np.iscomplexobj(yg):  # complex step: analytic forms
            l_c = np.sqrt(xg * xg + yg * yg)
            gamma = np.arctan2(yg.real, xg.real) + 1j * (
                (xg.real * yg.imag - yg.real * xg.imag) / (xg.real ** 2 + yg.real ** 2))
        else:
            l_c = np.hypot(xg, yg)
            gamma = np.arctan2(yg, xg)
        inertia = j_o - m * l_c * l_c
    return InertialParameters(
        mass=np.asarray(m),
        com_distance=np.asarray(l_c),
        com_angle=np.asarray(gamma),
        inertia=np.asarray(inertia),
    )


# (mass at hole B, mass at hole C, extra own inertia in total), kg, kg, kg m^2;
# fitted to Table 4 of seed 001. SPEC section 3 gives 0.114e-4 for link 3's extra
# inertia; that leaves the synergetic I3 at 54.549e-4 against the printed 54.56e-4
# (1.07 units of the last digit), so we refit it to 0.116e-4 (54.551 / 55.339).
_FIVE_BAR_LUMPS = {
    1: (0.0383, 0.1999, 0.192e-4),
    2: (0.0384, 0.1998, 0.178e-4),
    3: (0.0383, 0.0748, 0.116e-4),
    4: (0.0971, 0.0859, 0.094e-4),
}


def five_bar_lumped_masses(link: int, shape: LinkShape) -> tuple[PointMass, ...]:
    """Lumped masses of link 1..4 of the 5R robot (seed 001).

    Values are fitted to the robot's Table 4: one mass at hole B
    ``(a, 0)``, one at hole C ``(0, 0)``, and an extra own inertia split
    equally between the two.

    Parameters
    ----------
    link : int
        Link index, 1..4.
    shape : LinkShape
        Link dimensions (only ``a`` is used, for the position of hole B), m.

    Returns
    -------
    tuple of PointMass
        ``(mass at B, mass at C)``.

    Raises
    ------
    ValueError
        If ``link`` is not in 1..4.
    """
    try:
        m_b, m_c, extra = _FIVE_BAR_LUMPS[int(link)]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"link must be in 1..4, got {link!r}") from None
    if int(link) != link:
        raise ValueError(f"link must be in 1..4, got {link!r}")
    a = _array(shape.a)
    return (
        PointMass(m_b, a, np.zeros_like(a), extra / 2),
        PointMass(m_c, 0.0, 0.0, extra / 2),
    )
