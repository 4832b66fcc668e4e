"""Generate the 5R regression fixture (on the current kernel, v2: recorded again when v1 was retired in
0.2.0; index_samples="n" where the problem offers the choice): 16 random box designs, the two Table 3 designs with 8 gain-jittered copies
each, one diverging copy (kd1 = 5.5), Euler and RK4, 0.5 s.

``compute(rng)`` moves every design by one rounding unit first (tests/rounding.py), for the rounding
spread the test compares against; ``compute()`` is the fixture. Usage: python THIS OUT.npz
"""
import inspect
import sys

import numpy as np

from mechatron.problems import get_problem
from mechatron.problems.five_bar import FiveBar


def fixture_designs(p) -> np.ndarray:
    """The fixture's designs (33, n_var) of problem ``p``: 16 random box designs, the two Table 3 designs
    with 8 gain-jittered copies each, one diverging copy (kd1 = 5.5)."""
    draw = np.random.default_rng(2026)
    ref = p.reference_designs()
    X = [draw.uniform(p.xl, p.xu, (16, p.n_var))]
    for name in ("synergetic", "sequential"):
        batch = np.repeat(ref[name][None], 8, axis=0)
        batch[:, 45:51] *= draw.uniform(0.95, 1.05, (8, 6))
        X.append(batch)
    wild = ref["synergetic"].copy()
    wild[47] = 5.5
    return np.concatenate(X + [wild[None]])


def compute(rng=None) -> dict:
    """The fixture's arrays; with ``rng``, on designs moved by one rounding unit (random signs)."""
    opts = {}
    if "index_samples" in inspect.signature(FiveBar).parameters:
        opts["index_samples"] = "n"  # the left Riemann sum the fixture was written with
    out = {}
    for integ in ("euler", "rk4"):
        p = get_problem("five-bar", integrator=integ, final_time=0.5, **opts)
        X = fixture_designs(p)
        if rng is not None:
            X = X * (1.0 + rng.choice([-1.0, 1.0], size=X.shape) * np.finfo(float).eps)
        r = p.simulate(X)
        for k in ("objectives", "G", "constraint_distance", "max_abs_torque", "samples", "violation_count"):
            out[f"{integ}_{k}"] = np.asarray(getattr(r, k))
        for k, v in r.indices.items():
            out[f"{integ}_{k}"] = np.asarray(v)
        out[f"{integ}_status"] = np.asarray(r.status).astype("U10")
        out[f"{integ}_failure"] = np.asarray(r.failure).astype("U30")
    return out


if __name__ == "__main__":
    import collections

    out = compute()
    np.savez_compressed(sys.argv[1], **out)
    print({k: collections.Counter(v) for k, v in out.items() if k.endswith(("status", "failure"))})
