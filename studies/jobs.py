"""Seeded jobs over a process pool, the one way the studies fan their runs out."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rtctl.progress import Progress


def run_jobs(
    fn: Callable[[dict[str, Any]], Any],
    jobs: list[dict[str, Any]],
    workers: int,
    desc: str,
    label: str,
) -> list[Any]:
    """``fn`` over ``jobs`` in order (a spawn pool when ``workers > 1``; ``fn`` must be a
    module-level function), with a progress bar over runs that names each job's ``label``
    and ``seed``. The results do not depend on ``workers``: every run is seeded."""
    bar = Progress(len(jobs), desc=desc, unit="run")
    out: list[Any] = []
    try:
        if workers <= 1:
            for job in jobs:
                out.append(fn(job))
                bar.update(extra=f"done {job[label]} seed {job['seed']}")
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers) as pool:
                for job, r in zip(jobs, pool.imap(fn, jobs, chunksize=1), strict=True):
                    out.append(r)
                    bar.update(extra=f"done {job[label]} seed {job['seed']}")
    finally:
        bar.close()
    return out
