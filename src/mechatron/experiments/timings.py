"""Where a run's wall time goes: the seconds inside the problem's evaluations (:class:`EvaluationClock`,
``run.json``'s ``timings.evaluation_seconds``) and the recorded timings read back."""

from __future__ import annotations

import contextlib
import time


def recorded_seconds(info: dict, key: str) -> float | None:
    """``info["timings"][key]`` (seconds, checked by :func:`read_run_info`), or None when not recorded
    (a run.json written before the field existed)."""
    timings = info.get("timings") if isinstance(info.get("timings"), dict) else {}
    value = timings.get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


class EvaluationClock:
    """Sums the wall time (s) spent inside a problem's evaluations.

    :meth:`timing` wraps the problem instance's ``simulate`` (mechatron problems) and ``evaluate``
    (any pymoo problem) for the duration of a run; nested calls (``evaluate`` calling ``simulate``)
    count once. The wrappers only time: results are unchanged."""

    def __init__(self, seconds: float = 0.0):
        self.seconds, self._depth = float(seconds), 0

    def _timed(self, method):
        def timed(*args, **kwargs):
            if self._depth:
                return method(*args, **kwargs)
            self._depth += 1
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start
                self._depth -= 1
        return timed

    @contextlib.contextmanager
    def timing(self, problem):
        names = [n for n in ("simulate", "evaluate") if callable(getattr(problem, n, None))
                 and n not in vars(problem)]
        for name in names:
            setattr(problem, name, self._timed(getattr(problem, name)))
        try:
            yield self
        finally:
            for name in names:
                with contextlib.suppress(AttributeError):
                    delattr(problem, name)
