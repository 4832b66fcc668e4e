"""Generate the 3-DOF regression fixture (run on the code before a base change); the v1 kernel (the fixture predates v2)."""
import hashlib, json, sys
from importlib.resources import files
import numpy as np
from mechatron.io import physical_arguments, replicate_design
from mechatron.problems import get_problem
out = {}
for integ in ("euler", "rk4"):
    p = get_problem("serial-parallel-3dof", integrator=integ, kernel="v1")
    rng = np.random.default_rng(2026)
    X = rng.uniform(p.xl, p.xu, (32, p.n_var))
    results = {"random": p.simulate(X)}
    for name in ("tm", "sm"):
        design = json.loads(files("mechatron").joinpath(f"data/{name}_design.json").read_text())
        batch = replicate_design(design, 16, gain_jitter=0.05, seed=3)
        results[name] = p.simulate_physical(**physical_arguments(batch))
    for label, r in results.items():
        for k in ("objectives", "G", "constraint_distance", "max_abs_torque", "samples", "violation_count"):
            out[f"{integ}_{label}_{k}"] = np.asarray(getattr(r, k))
        out[f"{integ}_{label}_status"] = np.asarray(r.status).astype("U10")
np.savez_compressed(sys.argv[1], **out)
import collections
print({k: collections.Counter(v) for k, v in out.items() if k.endswith("status")})
