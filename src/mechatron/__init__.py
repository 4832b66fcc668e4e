"""mechatron: structure-control co-design of mechatronic systems.

Layout (numerical core first, leaves last):

- :mod:`mechatron.geometry`      link shape -> inertial parameters
- :mod:`mechatron.plants`        rigid-body models (M, C, G, kinematics)
- :mod:`mechatron.controllers`   control laws (PID variants)
- :mod:`mechatron.references`    reference trajectories (tasks)
- :mod:`mechatron.simulation`    the batched closed-loop simulator (numba kernel + slow reference)
- :mod:`mechatron.problems`      co-design problems in the pymoo ``Problem`` convention
- :mod:`mechatron.executors`     in-process and Dask evaluation backends
- :mod:`mechatron.io`            design files (JSON)
- :mod:`mechatron.plotting`, :mod:`mechatron.cli`   leaves: figures and the command line
"""

__version__ = "0.3.0"
