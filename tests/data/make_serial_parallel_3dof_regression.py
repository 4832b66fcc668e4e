"""Generate the 3-DOF regression fixture (run on the code before a base change), on the current kernel (v3;
recorded again when kernels v1 and v2 were retired in 0.2.0).

``compute(rng)`` moves every design input by one rounding unit first (tests/rounding.py), for the
rounding spread the test compares against; ``compute()`` is the fixture. Usage: python THIS OUT.npz
"""
import json
import sys
from importlib.resources import files

import numpy as np

from mechatron.io import physical_arguments, replicate_design
from mechatron.problems import get_problem


def compute(rng=None) -> dict:
    """The fixture's arrays; with ``rng``, on designs moved by one rounding unit (random signs)."""
    def moved(a):
        a = np.asarray(a, dtype=float)
        return a if rng is None else a * (1.0 + rng.choice([-1.0, 1.0], size=a.shape) * np.finfo(float).eps)

    out = {}
    for integ in ("euler", "rk4"):
        p = get_problem("serial-parallel-3dof", integrator=integ)
        draw = np.random.default_rng(2026)
        X = draw.uniform(p.xl, p.xu, (32, p.n_var))
        results = {"random": p.simulate(moved(X))}
        for name in ("tm", "sm"):
            design = json.loads(files("mechatron").joinpath(f"data/{name}_design.json").read_text())
            batch = physical_arguments(replicate_design(design, 16, gain_jitter=0.05, seed=3))
            results[name] = p.simulate_physical(**{k: moved(v) for k, v in batch.items()})
        for label, r in results.items():
            for k in ("objectives", "G", "constraint_distance", "max_abs_torque", "samples", "violation_count"):
                out[f"{integ}_{label}_{k}"] = np.asarray(getattr(r, k))
            out[f"{integ}_{label}_status"] = np.asarray(r.status).astype("U10")
    return out


if __name__ == "__main__":
    import collections

    out = compute()
    np.savez_compressed(sys.argv[1], **out)
    print({k: collections.Counter(v) for k, v in out.items() if k.endswith("status")})
