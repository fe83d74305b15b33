"""The parallel map: results in order, and warnings raised in workers raised again in the
caller."""

import time
import warnings
from functools import partial

import pytest

from rlseg_core.parallel import parallel_map


def _square_warning_on_odd(i: int, pause: float = 0.0) -> int:
    time.sleep(pause)  # lets threads overlap
    if i % 2:
        warnings.warn(f"item {i}: odd", RuntimeWarning, stacklevel=1)
    return i * i


def _slow_on_even(i: int) -> int:
    """Item 1 warns at once, while the even items still run."""
    return _square_warning_on_odd(i, pause=0.5 * (i % 2 == 0))


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_keep_their_order_and_workers_warnings_reach_the_caller(jobs):
    with pytest.warns(RuntimeWarning) as caught:
        out = parallel_map(_square_warning_on_odd, range(7), jobs=jobs, progress=False)
    assert out == [0, 1, 4, 9, 16, 25, 36]
    assert [str(w.message) for w in caught] == ["item 1: odd", "item 3: odd", "item 5: odd"]


def test_the_callers_filters_apply_to_workers_warnings():
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(RuntimeWarning, match="item 1: odd"):
            parallel_map(_slow_on_even, range(1, 6), jobs=2, progress=False)
        # the items still running when the caller stopped are cancelled without a word
        assert [str(w.message) for w in shown] == []
        warnings.simplefilter("ignore", RuntimeWarning)
        assert parallel_map(_square_warning_on_odd, [1, 2], jobs=2, progress=False) == [1, 4]


def test_a_threading_backend_leaves_the_callers_warning_state_alone():
    from joblib import parallel_config

    before = warnings.showwarning
    with pytest.warns(RuntimeWarning) as caught, parallel_config(backend="threading"):
        slow = partial(_square_warning_on_odd, pause=0.02)
        out = parallel_map(slow, range(40), jobs=4, progress=False)
    assert out == [i * i for i in range(40)] and warnings.showwarning is before
    expected = sorted(f"item {i}: odd" for i in range(1, 40, 2))
    assert sorted(str(w.message) for w in caught) == expected
