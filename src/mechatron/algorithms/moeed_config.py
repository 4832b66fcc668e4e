"""MOEED's configuration: the option values, the presets (:data:`PRESETS`) and :class:`MOEEDConfig`
(phase switch, budgets), and the option checks the pymoo adapters share.

The algorithm itself is :mod:`mechatron.algorithms.moeed`, which re-exports every name here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mechatron.algorithms.de import BOUND_HANDLING

PHASE2_SELECTION = ("non-dominated", "dominates-base")
PHASE1_SELECTION = ("replace", "crowding")
ADAPTATION = ("none", "jde", "shade")
"""``"none"``: ``F`` and ``CR`` drawn per generation (the paper). ``"jde"`` (Brest et al. 2006):
in phase 1 each base member carries its own ``F_i`` and ``CR_i`` (starting at the middle of
the ``F`` and ``CR`` intervals); before a trial is bred, with probability ``JDE_TAU`` each is
redrawn (``F_i`` from ``U[F]``, ``CR_i`` from ``U[0, 1]``), and the values travel with the trial
when it survives selection, so settings that breed survivors spread. ``"shade"`` (Tanabe and
Fukunaga 2013, success history): a memory of ``SHADE_MEMORY`` pairs ``(M_F, M_CR)``, all
starting at the middle of the ``F`` and ``CR`` intervals; each phase-1 trial draws one pair
at random, ``CR_i ~ N(M_CR, 0.1)`` clipped to [0, 1] and ``F_i ~ Cauchy(M_F, 0.1)`` clipped to
the ``F`` interval; after selection, if any trial survived into the base population, the next
memory slot (cyclically) becomes the Lehmer mean of the survivors' ``F_i`` and the mean of
their ``CR_i`` (unweighted: no scalar fitness improvement exists with several objectives).
Phase 2 is unchanged in both."""
JDE_TAU = 0.1
SHADE_MEMORY = 5
CONSTRAINT_HANDLING = ("dominance", "epsilon")
"""``"dominance"``: the constrained dominance of :mod:`mechatron.algorithms.dominance` (the paper).
``"epsilon"`` (Takahama and Sakai's epsilon-constrained method, its level schedule): in the
phase-1 selection an infeasible design whose constraint distance is at most ``epsilon(t)``
ranks as a feasible one (by its objectives), so the base population can cross infeasible
gaps between feasible regions; ``epsilon(0)`` is the constraint distance of the
``EPSILON_THETA`` quantile of the initial population (failed designs aside), and
``epsilon(t) = epsilon(0) (1 - t / T_c)^EPSILON_CP`` for generations ``t < T_c =
EPSILON_SHARE x`` the phase-1 generations, 0 after. The archive still takes only truly
feasible designs, and phase 2 is unchanged."""
EPSILON_THETA = 0.2
EPSILON_CP = 5.0
EPSILON_SHARE = 0.8
PYMOO_OPTIONS = ("output", "display", "callback", "archive", "save_history", "verbose", "seed", "evaluator")
"""Keyword options passed on to ``pymoo.core.algorithm.Algorithm`` (it would swallow any other)."""


def refuse_unknown_options(owner: str, options: dict, valid) -> None:
    """TypeError naming the unknown keys of ``options`` and the ``valid`` ones."""
    unknown = [k for k in options if k not in valid]
    if unknown:
        raise TypeError(f"{owner}: unknown option(s) {', '.join(map(repr, unknown))}; "
                        f"valid options: {', '.join(valid)}")


class EmptyArchiveWarning(UserWarning):
    """A MOEED/MODE run ended with an empty external archive (no feasible design found)."""


def check_moeed_eef(eef, alternative: str = "MODE") -> None:
    """ValueError unless ``0 < eef < 1`` (MOEED proper; ``alternative`` names the eef = 1 option)."""
    if isinstance(eef, bool) or not isinstance(eef, (int, float)) or not (0.0 < eef < 1.0):
        raise ValueError(f"eef must be in (0, 1) (the share of generations before exhaustive exploitation), "
                         f"got {eef!r}; use {alternative} for no exhaustive exploitation")


def _interval(name: str, value, low: float, high: float) -> tuple[float, float]:
    pair = (float(value), float(value)) if np.isscalar(value) else tuple(float(v) for v in value)
    if len(pair) != 2 or not (low <= pair[0] <= pair[1] <= high):
        raise ValueError(f"{name} must be a number or an interval (low, high) within [{low}, {high}], got {value!r}")
    return pair


PRESETS = {
    "paper": {"eef": 0.54, "F": (0.3, 0.9), "CR": 0.85, "phase1_selection": "replace", "adaptation": "none",
              "constraint_handling": "dominance"},
    "improved": {"eef": 0.9, "F": (0.3, 0.9), "CR": 0.3, "phase1_selection": "crowding", "adaptation": "none",
                 "constraint_handling": "dominance"},
    "improved-2": {"eef": 0.9, "F": (0.1, 1.0), "CR": 0.3, "phase1_selection": "crowding", "adaptation": "shade",
                   "constraint_handling": "epsilon"},
}
"""Values of the preset-governed options (``None`` in :class:`MOEEDConfig` = the preset's value).

``"paper"`` is seed 000's MOEED; ``"improved"`` keeps its archive and phase 2 and changes
three things, each chosen by the measurements in docs/moeed-improved.md: GDE3's selection
with crowding in phase 1 (the paper's one-to-one replacement lets the base population
collapse onto one end of a concave front, ZDT2), ``CR = 0.3`` (the paper's 0.85 converges
~10x slower on ZDT1-3 at 19,000 evaluations) and ``eef = 0.9`` (phase 1 spends most of
the budget; phase 2 refines the archive). ``"improved-2"`` (issue 19) is ``"improved"`` with
SHADE's success-history ``F`` and ``CR`` (:data:`ADAPTATION`; ``CR = 0.3`` is the memory's
start, and ``F`` ranges over SHADE's (0, 1], from 0.1: ``F = (0.1, 1.0)``, phase 2 included) and the epsilon-level constraint handling (:data:`CONSTRAINT_HANDLING`). A preset's
values never change once released (a run records only the preset's name, and a resumed run
must continue as it started): a stronger set of values is a new name.
"""


@dataclass(frozen=True)
class MOEEDConfig:
    """Frozen hyper-parameters (paper defaults); see the module docstring.

    ``preset`` (``"paper"``, ``"improved"`` or ``"improved-2"``, :data:`PRESETS`) fills ``eef``,
    ``F``, ``CR``, ``phase1_selection``, ``adaptation`` and ``constraint_handling`` where they are left
    ``None``; a value given explicitly wins.
    """

    pop_size: int = 100
    second_pop_size: int = 200
    archive_size: int = 1000
    grid_divisions: int = 10
    cell_capacity: int = 40
    eef: float | None = None  # paper: 0.54
    max_generations: int = 6000
    F: tuple | float | None = None  # paper: (0.3, 0.9)
    CR: tuple | float | None = None  # paper: 0.85
    bound_handling: str = "clip"
    phase2_selection: str = "non-dominated"
    archive_initial: bool = True
    phase1_selection: str | None = None  # paper: "replace"
    preset: str = "paper"
    max_evaluations: int | None = None  # a budget: run until it is spent (see ``for_budget``)
    adaptation: str | None = None  # paper: "none"; "jde", "shade": F and CR adapted in phase 1 (ADAPTATION)
    constraint_handling: str | None = None  # paper: "dominance"; "epsilon": a level schedule (CONSTRAINT_HANDLING)

    def __post_init__(self) -> None:
        def positive_int(name, minimum=1):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= minimum):
                raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")

        if not (isinstance(self.preset, str) and self.preset in PRESETS):
            raise ValueError(f"preset must be one of {', '.join(map(repr, PRESETS))}, got {self.preset!r}")
        for name, value in PRESETS[self.preset].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        positive_int("pop_size", 4)  # rand/1: r1, r2, r3 distinct and distinct from the target
        for name in ("second_pop_size", "archive_size", "grid_divisions", "cell_capacity", "max_generations"):
            positive_int(name)
        if self.max_evaluations is not None:
            positive_int("max_evaluations")
        if isinstance(self.eef, bool) or not isinstance(self.eef, (int, float)) or not (0.0 < self.eef <= 1.0):
            raise ValueError(f"eef must be in (0, 1] (1 = MODE, no exhaustive exploitation), got {self.eef!r}")
        object.__setattr__(self, "F", _interval("F", self.F, 0.0, 2.0))
        object.__setattr__(self, "CR", _interval("CR", self.CR, 0.0, 1.0))
        if self.bound_handling not in BOUND_HANDLING:
            raise ValueError(f"bound_handling must be one of {BOUND_HANDLING}, got {self.bound_handling!r}")
        if self.phase1_selection not in PHASE1_SELECTION:
            raise ValueError(f"phase1_selection must be one of {PHASE1_SELECTION}, got {self.phase1_selection!r}")
        if self.phase2_selection not in PHASE2_SELECTION:
            raise ValueError(f"phase2_selection must be one of {PHASE2_SELECTION}, got {self.phase2_selection!r}")
        if self.adaptation not in ADAPTATION:
            raise ValueError(f"adaptation must be one of {ADAPTATION}, got {self.adaptation!r}")
        if self.constraint_handling not in CONSTRAINT_HANDLING:
            raise ValueError(f"constraint_handling must be one of {CONSTRAINT_HANDLING}, "
                             f"got {self.constraint_handling!r}")

    @property
    def epsilon_generations(self) -> int:
        """``T_c``: the generations over which the epsilon level falls to 0 (:data:`CONSTRAINT_HANDLING`)."""
        return max(1, int(round(EPSILON_SHARE * self.phase1_generations)))

    @property
    def phase1_generations(self) -> int:
        return int(round(self.eef * self.max_generations))

    def evaluations(self, generations: int | None = None) -> int:
        """Evaluations after ``generations`` (default: ``max_generations``), the initial population included.

        The plan: a phase-2 generation met with an empty archive (no feasible design found
        yet) runs as a phase-1 generation of ``pop_size`` trials instead of
        ``second_pop_size``, so a run with ``max_evaluations`` then needs more generations
        to spend its budget; the state's ``n_evaluations`` is the true count.
        """
        g = self.max_generations if generations is None else generations
        g1 = min(g, self.phase1_generations)
        return self.pop_size * (1 + g1) + self.second_pop_size * (g - g1)

    @classmethod
    def for_budget(cls, evaluations: int, **options) -> "MOEEDConfig":
        """The configuration that spends ``evaluations``: ``max_evaluations = evaluations`` and the
        fewest ``max_generations`` reaching it as planned (the phase switch is taken from it).

        A run stops at the first generation that reaches the budget, so it spends
        ``evaluations`` plus less than one generation. ValueError for a budget below the
        initial population and one generation.
        """
        if not (isinstance(evaluations, (int, np.integer)) and not isinstance(evaluations, bool)
                and evaluations > 0):
            raise ValueError(f"evaluations must be a positive integer, got {evaluations!r}")
        probe = cls(**{**options, "max_generations": 1, "max_evaluations": int(evaluations)})
        if evaluations < probe.evaluations():
            raise ValueError(f"evaluations must be >= {probe.evaluations()} (the initial population of pop_size "
                             f"{probe.pop_size} and one generation), got {evaluations!r}")
        low, high = 1, 1
        while replace(probe, max_generations=high).evaluations() < evaluations:  # evaluations rise with g
            low, high = high, 2 * high
        while low < high:  # the fewest generations reaching the budget
            mid = (low + high) // 2
            if replace(probe, max_generations=mid).evaluations() >= evaluations:
                high = mid
            else:
                low = mid + 1
        return replace(probe, max_generations=high)
