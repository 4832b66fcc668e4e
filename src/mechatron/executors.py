"""Evaluation backends: in-process (default, parallel over the cores) and Dask distributed.

:func:`simulate_distributed` splits a population into one chunk per worker thread, runs
:func:`mechatron.simulation.simulate_batch` on each worker and stitches the chunks back in
order, so the result is identical to an in-process evaluation (every design's
simulation is independent and deterministic).
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from mechatron.simulation import ClosedLoop, RawSimulation, SimulationSettings, simulate_batch

def simulate_distributed(client, loop: ClosedLoop, theta, settings: SimulationSettings,
                         record: bool = False, chunks: int | None = None, initial_states=None) -> RawSimulation:
    """Evaluate ``theta`` (N, n_theta) on a ``distributed.Client``; same result as in-process.

    ``chunks`` defaults to the number of worker threads of the cluster; ``initial_states``
    (N, n_states) as in :func:`mechatron.simulation.simulate_batch`.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=complex if np.iscomplexobj(theta) else float))
    if len(theta) == 0:
        return simulate_batch(loop, theta, settings, record=record, initial_states=initial_states)
    if chunks is None:
        chunks = max(1, sum(client.nthreads().values()))
    bounds = np.array_split(np.arange(len(theta)), min(chunks, len(theta)))
    parts = [theta[b] for b in bounds if len(b)]
    starts = [None if initial_states is None else np.asarray(initial_states)[b] for b in bounds if len(b)]
    futures = client.map(simulate_batch, [loop] * len(parts), parts, [settings] * len(parts),
                         [record] * len(parts), starts, pure=False)
    results = client.gather(futures)
    merged = {}
    for name in (f.name for f in fields(RawSimulation)):
        values = [getattr(r, name) for r in results]
        merged[name] = None if values[0] is None else np.concatenate(values, axis=0)
    return RawSimulation(**merged)
