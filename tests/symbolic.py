"""SymPy helpers shared by the symbolic oracles of the plants (tests only)."""

import sympy as sp


def christoffel_coriolis(M, q, dq) -> sp.Matrix:
    """Coriolis matrix of inertia ``M(q)`` from the Christoffel symbols of the first kind:
    ``C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k``."""
    n = len(q)
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(sp.Rational(1, 2) * (sp.diff(M[i, j], q[k]) + sp.diff(M[i, k], q[j]) - sp.diff(M[j, k], q[i]))
                          * dq[k] for k in range(n))
    return C
