"""Parallel map with a progress bar, through joblib (so ``parallel_config`` picks the backend)."""

from __future__ import annotations

import threading
import warnings
from collections.abc import Callable, Iterable
from typing import Any


class _Recorded:
    """Picklable job: ``function(item)`` and the warnings it raised in a worker process, where
    they would otherwise be printed in the worker's own form. Run in a thread (a threading
    backend, or a cluster's worker threads) it records none, as recording swaps the process's
    warning state, which is not safe while other threads run."""

    def __init__(self, function: Callable):
        self.function = function

    def __call__(self, item) -> tuple[Any, list[warnings.WarningMessage]]:
        if threading.current_thread() is not threading.main_thread():
            return self.function(item), []
        with warnings.catch_warnings(record=True) as caught:
            result = self.function(item)
        return result, caught


def parallel_map(
    function: Callable, items: Iterable[Any], jobs: int = 1, desc: str = "", progress: bool = True
) -> list:
    """``[function(item) for item in items]``, in parallel over ``jobs`` workers, in order.

    Runs through :class:`joblib.Parallel`, so wrapping the call in
    ``joblib.parallel_config(backend="dask")`` (or ``"ray"``) sends the work to a cluster.
    A progress bar counts finished items. Warnings raised in a worker are raised again in the
    caller's process, as each item finishes, so its filters and display apply to them. If the
    caller stops early (a warning its filters turn into an error, an item's error, Ctrl-C),
    the remaining items are cancelled.
    """
    # imported when first needed: joblib costs 70 ms, tqdm.auto (with asyncio) 60 ms, and
    # loading models to segment a frame needs neither
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    items = list(items)
    if jobs == 1:
        return [function(item) for item in tqdm(items, desc=desc, disable=not progress)]
    results = Parallel(n_jobs=jobs, return_as="generator")(
        delayed(_Recorded(function))(item) for item in items
    )
    out = []
    with tqdm(total=len(items), desc=desc, disable=not progress) as bar:
        try:
            for result, caught in results:
                for w in caught:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                out.append(result)
                bar.update()
        except BaseException:
            # the caller stops (an error, a warning its filters raise, Ctrl-C): cancel the
            # remaining items without joblib's advice on tuning the item iterator
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", _JOBLIB_EXIT_EARLY, UserWarning)
                results.close()
            raise
    return out


#: What joblib warns when its result generator is closed before the last item.
_JOBLIB_EXIT_EARLY = r".*(have been successfully executed|have been cancelled)"
