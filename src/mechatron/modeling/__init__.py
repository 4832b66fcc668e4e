"""The modelling layer: a machine from its Lagrangian to the batched closed-loop evaluator.

>>> from mechatron.modeling import LagrangianModel
>>> model = LagrangianModel(coordinates=[q1, q2], velocities=[dq1, dq2], parameters=[...],
...                         kinetic_energy=T, potential_energy=V, outputs=[x, y])
>>> loop = model.closed_loop(reference=..., control=..., running_cost=..., n_costs=2)

See ``docs/modelling.md``.
"""

from mechatron.modeling.lagrangian import LagrangianModel, ModelError

__all__ = ["LagrangianModel", "ModelError"]
