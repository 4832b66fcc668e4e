"""Evaluation backends: in-process (default, parallel over the cores) and Dask distributed.

:func:`simulate_distributed` splits a population into one chunk per worker thread, runs
:func:`mechatron.simulation.simulate_batch` on each worker and stitches the chunks back in
order, so the result is identical to an in-process evaluation (every design's
simulation is independent and deterministic). :func:`dask_client` opens the client the
command line's ``--scheduler ADDRESS`` / ``--local-cluster N`` ask for (see docs/cluster.md).
"""

from __future__ import annotations

import contextlib
from dataclasses import fields

import numpy as np

from mechatron.simulation import ClosedLoop, RawSimulation, SimulationSettings, simulate_batch

_SCATTERED: dict = {}  # (client id, id(loop), id(settings)) -> (loop, settings, their futures on the workers)


def _scattered(client, loop: ClosedLoop, settings: SimulationSettings):
    """``loop`` and ``settings`` sent to every worker once per client (futures), not with every chunk:
    unpickling a closed loop (its compiled kernel) on a worker costs far more than a generation's
    scheduling."""
    key = (client.id, id(loop), id(settings))
    entry = _SCATTERED.get(key)
    if entry is None or entry[0] is not loop or entry[1] is not settings:
        if len(_SCATTERED) > 16:
            _SCATTERED.clear()
        futures = client.scatter([loop, settings], broadcast=True, hash=False)
        entry = _SCATTERED[key] = (loop, settings, *futures)
    return entry[2], entry[3]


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
    loop_on_workers, settings_on_workers = _scattered(client, loop, settings)
    futures = client.map(simulate_batch, [loop_on_workers] * len(parts), parts, [settings_on_workers] * len(parts),
                         [record] * len(parts), starts, pure=False)
    results = client.gather(futures)
    merged = {}
    for name in (f.name for f in fields(RawSimulation)):
        values = [getattr(r, name) for r in results]
        merged[name] = None if values[0] is None else np.concatenate(values, axis=0)
    return RawSimulation(**merged)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, local_cluster: int | None = None):
    """A ``distributed.Client`` for ``with``: to the scheduler at ``scheduler`` (e.g.
    ``tcp://10.0.0.5:8786``, or a scheduler file ``*.json``), or to a new ``LocalCluster`` of
    ``local_cluster`` worker processes (one thread each) that is closed afterwards; None (no
    cluster) when neither is given. ValueError naming the option for bad values or both at once.
    """
    if scheduler is not None and local_cluster is not None:
        raise ValueError("give --scheduler ADDRESS or --local-cluster N, not both")
    if local_cluster is not None and (isinstance(local_cluster, bool) or not isinstance(local_cluster, int)
                                      or local_cluster < 1):
        raise ValueError(f"local_cluster must be a positive integer (workers), got {local_cluster!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ValueError(f"scheduler must be a scheduler address such as tcp://HOST:8786, got {scheduler!r}")
    if scheduler is None and local_cluster is None:
        yield None
        return
    from distributed import Client, LocalCluster

    if local_cluster is not None:
        with LocalCluster(n_workers=local_cluster, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            yield client
        return
    try:
        if scheduler.endswith(".json"):
            client = Client(scheduler_file=scheduler, timeout="30s")
        else:
            client = Client(scheduler, timeout="30s")
    except (OSError, TimeoutError) as error:
        raise ValueError(f"scheduler: cannot reach {scheduler!r}: {error}") from None
    with client:
        yield client
