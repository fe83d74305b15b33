"""Parallel map with a progress bar, through joblib (so ``parallel_config`` picks the backend)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any


def parallel_map(
    function: Callable, items: Iterable[Any], jobs: int = 1, desc: str = "", progress: bool = True
) -> list:
    """``[function(item) for item in items]``, in parallel over ``jobs`` workers, in order.

    Runs through :class:`joblib.Parallel`, so wrapping the call in
    ``joblib.parallel_config(backend="dask")`` (or ``"ray"``) sends the work to a cluster.
    A progress bar counts finished items.
    """
    # imported when first needed: joblib costs 70 ms, tqdm.auto (with asyncio) 60 ms, and
    # loading models to segment a frame needs neither
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    items = list(items)
    if jobs == 1:
        return [function(item) for item in tqdm(items, desc=desc, disable=not progress)]
    results = Parallel(n_jobs=jobs, return_as="generator")(
        delayed(function)(item) for item in items
    )
    return list(tqdm(results, total=len(items), desc=desc, disable=not progress))
