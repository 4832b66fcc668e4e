"""Tests of mechatron.geometry (link outline and inertial parameters)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from shapely.geometry import Polygon

from mechatron.geometry import (
    ALUMINIUM_DENSITY,
    STEEL_DENSITY,
    InertialParameters,
    LinkShape,
    PointMass,
    five_bar_lumped_masses,
    inertial_parameters,
    outline,
)

FIELDS = ("a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k")


def _random_params(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Valid random dimensions (m), with f, g > 0 and 0 < h..k inside limits."""
    a = rng.uniform(0.05, 0.4, n)
    b = rng.uniform(0.01, 0.05, n)
    c = rng.uniform(0.01, 0.05, n)
    d = rng.uniform(0.01, 0.05, n)
    e = rng.uniform(0.002, 0.01, n)
    f = rng.uniform(0.001, 0.03, n)
    g = rng.uniform(0.001, 0.03, n)
    length = a + b + d
    h = rng.uniform(0.05, 0.95, n) * length
    i = rng.uniform(0.05, 0.95, n) * (length - h)
    j = rng.uniform(0.05, 0.95, n) * length
    k = rng.uniform(0.05, 0.95, n) * (length - j)
    return dict(a=a, b=b, c=c, d=d, e=e, f=f, g=g, h=h, i=i, j=j, k=k)


def _vertices(p: dict[str, float]) -> list[tuple[float, float]]:
    """The outline written out again from the model description."""
    a, b, c, d, f, g, h, i, j, k = (p[n] for n in "abcdfghijk")
    return [
        (-b, -c / 2),
        (-b + j, -c / 2 - g),
        (a + d - k, -c / 2 - g),
        (a + d, -c / 2),
        (a + d, c / 2),
        (a + d - i, c / 2 + f),
        (-b + h, c / 2 + f),
        (-b, c / 2),
    ]


def _polar_moment_by_quadrature(p: dict[str, float]) -> float:
    """J_O = ∫∫ (x^2 + y^2) dy dx over the outline, by adaptive quadrature in x.

    For every x the section is the interval [y_low(x), y_up(x)] (both edges
    piecewise linear), so the inner integral is done in closed form.
    """
    a, b, c, d, f, g, h, i, j, k = (p[n] for n in "abcdfghijk")
    left, right = -b, a + d
    up_x = [left, left + h, right - i, right]
    up_y = [c / 2, c / 2 + f, c / 2 + f, c / 2]
    lo_x = [left, left + j, right - k, right]
    lo_y = [-c / 2, -c / 2 - g, -c / 2 - g, -c / 2]

    def section(x: float) -> float:
        yu = np.interp(x, up_x, up_y)
        yl = np.interp(x, lo_x, lo_y)
        return x * x * (yu - yl) + (yu**3 - yl**3) / 3.0

    kinks = sorted({left + h, right - i, left + j, right - k})
    val, _ = quad(section, left, right, points=kinks, epsabs=0.0, epsrel=1e-12, limit=200)
    return val


# --------------------------------------------------------------------------
# 1. Against independent computations
# --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(20))
def test_against_shapely_and_quadrature(seed):
    rng = np.random.default_rng(seed)
    p = {n: float(v[0]) for n, v in _random_params(rng, 1).items()}
    shape = LinkShape(**p)
    rho = ALUMINIUM_DENSITY

    verts = _vertices(p)
    np.testing.assert_allclose(outline(shape), np.array(verts), rtol=0, atol=1e-15)

    poly = Polygon(verts)
    assert poly.is_valid
    area = poly.area
    xc, yc = poly.centroid.x, poly.centroid.y
    j_o = _polar_moment_by_quadrature(p)

    out = inertial_parameters(shape)
    m = rho * p["e"] * area
    np.testing.assert_allclose(out.mass, m, rtol=1e-12)
    np.testing.assert_allclose(out.com_distance, math.hypot(xc, yc), rtol=1e-10)
    np.testing.assert_allclose(out.com_angle, math.atan2(yc, xc), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        out.inertia, rho * p["e"] * j_o - m * (xc**2 + yc**2), rtol=1e-9
    )


def test_lumped_mass_parallel_axis():
    # A plate of zero thickness leaves just the point masses.
    shape = LinkShape(0.2, 0.02, 0.03, 0.02, 0.0)
    pm = PointMass(0.5, 0.1, 0.03, inertia=2e-5)
    out = inertial_parameters(shape, [pm])
    np.testing.assert_allclose(out.mass, 0.5)
    np.testing.assert_allclose(out.com_distance, math.hypot(0.1, 0.03))
    np.testing.assert_allclose(out.com_angle, math.atan2(0.03, 0.1))
    np.testing.assert_allclose(out.inertia, 2e-5, rtol=1e-9)

    # Two masses: I about their common COM (Huygens-Steiner by hand).
    pms = [PointMass(1.0, 0.0, 0.0, 1e-5), PointMass(3.0, 0.4, 0.0, 2e-5)]
    out = inertial_parameters(shape, pms)
    xg = 3.0 * 0.4 / 4.0
    np.testing.assert_allclose(out.com_distance, xg)
    np.testing.assert_allclose(
        out.inertia, 1e-5 + 2e-5 + 1.0 * xg**2 + 3.0 * (0.4 - xg) ** 2, rtol=1e-12
    )


def test_constants():
    assert ALUMINIUM_DENSITY == 2710.0
    assert STEEL_DENSITY == 7840.0


# --------------------------------------------------------------------------
# 2. Seed 001, Table 4 (geometry from Table 3 with the Table 1 minima)
# --------------------------------------------------------------------------

_C = [0.0381, 0.0381, 0.03175, 0.03175]
_GEOMETRY = {
    "synergetic": dict(a=[0.1361, 0.1343, 0.3393, 0.3619], b=[0.0360, 0.0202, 0.015, 0.015]),
    "sequential": dict(a=[0.1361, 0.1361, 0.3414, 0.3569], b=[0.0409, 0.01905, 0.015, 0.015]),
}
# (quantity, printed value per link for (synergetic, sequential), unit of the last digit)
_TABLE4 = {
    "mass": ([(0.3609, 0.3640), (0.3493, 0.3497), (0.3149, 0.3160), (0.3971, 0.3944)], 1e-4),
    "com_distance": (
        [(0.0340, 0.0334), (0.0353, 0.0360), (0.1500, 0.1510), (0.1860, 0.1835)],
        1e-4,
    ),
    "com_angle": ([(0.0, 0.0)] * 4, 1e-4),
    "inertia": (
        [(10.91e-4, 11.07e-4), (10.18e-4, 10.44e-4), (54.56e-4, 55.33e-4), (87.50e-4, 84.81e-4)],
        0.01e-4,
    ),
}



def _table4_cases():
    for design_idx, design in enumerate(("synergetic", "sequential")):
        for link in (1, 2, 3, 4):
            for quantity, (values, unit) in _TABLE4.items():
                expected = values[link - 1][design_idx]
                yield pytest.param(
                    design, link, quantity, expected, unit,
                    id=f"{design}-link{link}-{quantity}",
                )


def _table4_shape(design: str, link: int) -> LinkShape:
    g = _GEOMETRY[design]
    return LinkShape(
        a=g["a"][link - 1], b=g["b"][link - 1], c=_C[link - 1], d=0.015, e=0.00635
    )


@pytest.mark.parametrize("design, link, quantity, expected, unit", list(_table4_cases()))
def test_seed001_table4(design, link, quantity, expected, unit):
    shape = _table4_shape(design, link)
    out = inertial_parameters(shape, five_bar_lumped_masses(link, shape))
    value = float(getattr(out, quantity))
    # Within one unit of the last printed digit (tiny slack for float round-off only).
    assert abs(value - expected) <= unit * (1 + 1e-9), (
        f"{quantity}: model {value:.6g}, printed {expected:.6g}"
    )


def test_five_bar_lumped_masses_layout():
    shape = LinkShape(np.array([0.1, 0.2]), 0.02, 0.03, 0.015, 0.00635)
    at_b, at_c = five_bar_lumped_masses(1, shape)
    np.testing.assert_allclose(at_b.x, [0.1, 0.2])
    np.testing.assert_allclose(at_b.y, 0.0)
    assert at_c.x == 0.0 and at_c.y == 0.0
    assert at_b.mass == pytest.approx(0.0383) and at_c.mass == pytest.approx(0.1999)
    assert at_b.inertia == pytest.approx(0.096e-4) and at_c.inertia == pytest.approx(0.096e-4)


# --------------------------------------------------------------------------
# 3. Vectorisation, f = g = 0, NaN propagation
# --------------------------------------------------------------------------


def test_batch_equals_scalar_calls():
    rng = np.random.default_rng(123)
    n = 17
    params = _random_params(rng, n)
    lump_m = rng.uniform(0.01, 0.2, n)
    lump_x = rng.uniform(-0.05, 0.3, n)
    shape = LinkShape(**params)
    lumps = [PointMass(lump_m, lump_x, 0.0, 1e-6), PointMass(0.05, 0.0, 0.01)]
    batch = inertial_parameters(shape, lumps)
    verts = outline(shape)
    assert verts.shape == (n, 8, 2)
    for name in ("mass", "com_distance", "com_angle", "inertia"):
        assert np.shape(getattr(batch, name)) == (n,)
    for q in range(n):
        s = LinkShape(**{k: float(v[q]) for k, v in params.items()})
        one = inertial_parameters(
            s, [PointMass(float(lump_m[q]), float(lump_x[q]), 0.0, 1e-6), lumps[1]]
        )
        for name in ("mass", "com_distance", "com_angle", "inertia"):
            np.testing.assert_allclose(getattr(batch, name)[q], getattr(one, name), rtol=1e-14)
        np.testing.assert_allclose(verts[q], outline(s), rtol=0, atol=0)


def test_broadcasting_mixed_shapes():
    a = np.linspace(0.1, 0.3, 5)
    shape = LinkShape(a, 0.02, np.array([[0.03], [0.04]]), 0.015, 0.00635)
    out = inertial_parameters(shape, [PointMass(0.1, a, 0.0)])
    assert isinstance(out, InertialParameters)
    assert np.shape(out.mass) == (2, 5)
    assert outline(shape).shape == (2, 5, 8, 2)


def test_flat_plate_gamma_zero_and_h_to_k_irrelevant():
    rng = np.random.default_rng(7)
    params = _random_params(rng, 50)
    params["f"] = np.zeros(50)
    params["g"] = np.zeros(50)
    shape = LinkShape(**params)
    lumps = five_bar_lumped_masses(3, shape)
    out = inertial_parameters(shape, lumps)
    assert np.all(out.com_angle == 0.0)

    plain = {k: v for k, v in params.items() if k not in "hijk"}
    ref = inertial_parameters(LinkShape(**plain), lumps)
    for name in ("mass", "com_distance", "com_angle", "inertia"):
        np.testing.assert_array_equal(getattr(out, name), getattr(ref, name))

    # And against the rectangle in closed form (no lumps).
    a, b, c, d, e = (params[n] for n in "abcde")
    w = a + b + d
    xm = (a + d - b) / 2
    m = ALUMINIUM_DENSITY * e * w * c
    bare = inertial_parameters(shape)
    np.testing.assert_allclose(bare.mass, m, rtol=1e-13)
    np.testing.assert_allclose(bare.com_distance, np.abs(xm), rtol=1e-12)
    np.testing.assert_allclose(bare.inertia, m * (w**2 + c**2) / 12, rtol=1e-10)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -0.01, 0.0])
@pytest.mark.parametrize("field", FIELDS)
def test_bad_input_never_raises(field, bad):
    params = dict(a=0.2, b=0.02, c=0.03, d=0.015, e=0.00635, f=0.01, g=0.01,
                  h=0.05, i=0.05, j=0.05, k=0.05)
    params[field] = np.array([bad, params[field]])
    shape = LinkShape(**params)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = inertial_parameters(shape, five_bar_lumped_masses(2, shape))
        outline(shape)
    if np.isnan(bad):
        for name in ("mass", "com_distance", "com_angle", "inertia"):
            assert np.isnan(getattr(out, name)[0]), name
    # The untouched design in the batch is unaffected.
    ref = inertial_parameters(
        LinkShape(**{k: v[1] if np.ndim(v) else v for k, v in params.items()}),
        five_bar_lumped_masses(2, LinkShape(**{k: v[1] if np.ndim(v) else v for k, v in params.items()})),
    )
    np.testing.assert_allclose(out.inertia[1], ref.inertia, rtol=1e-14)


def test_nan_in_lumped_mass_propagates():
    shape = LinkShape(0.2, 0.02, 0.03, 0.015, 0.00635)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = inertial_parameters(shape, [PointMass(np.nan, 0.1, 0.0)])
        empty = inertial_parameters(LinkShape(0.2, 0.02, 0.03, 0.015, 0.0))  # zero mass
    assert np.isnan(out.mass) and np.isnan(out.inertia) and np.isnan(out.com_distance)
    assert np.isnan(empty.com_distance)


# --------------------------------------------------------------------------
# 4. Link index check
# --------------------------------------------------------------------------


@pytest.mark.parametrize("link", [0, 5, -1, 2.5, "x"])
def test_five_bar_lumped_masses_bad_link(link):
    shape = LinkShape(0.2, 0.02, 0.03, 0.015, 0.00635)
    with pytest.raises(ValueError, match=r"1\.\.4"):
        five_bar_lumped_masses(link, shape)
