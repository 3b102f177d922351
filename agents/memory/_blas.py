"""Keep the memory's numerics on one BLAS thread: set once for the process, never toggled.

Its matrices are tiny (D x D covariances, products of a few hundred rows), so OpenBLAS
threads only add synchronisation: on this 2-core machine under load a training fold ran 3x
slower with two BLAS threads than with one.

The limit used to be set and restored around each call. BLAS thread counts are process-wide,
and the memory agent calls the memory from two worker threads at once (recognition and
learning), so one call's restore undid the other's limit mid-computation. Worse, measured with
OpenBLAS 0.3.31 here: once the main thread has set a count, a later set from a worker thread is
silently ignored, so restores from the main thread (the offline experiment, tests) left the
agent's lanes on every core. So the first call sets the limit, under a lock, and it stays: a
process that uses the memory computes BLAS on one thread from then on.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

P = ParamSpec("P")
R = TypeVar("R")

_lock = threading.Lock()
_limited = False


def limit_blas_to_one_thread() -> None:
    """Limit BLAS to one thread for the whole process, once (later calls do nothing)."""
    global _limited
    if _limited:
        return
    with _lock:
        if not _limited:  # scanning loaded libraries is not import-time work: done on first use
            ThreadpoolController().limit(limits=1, user_api="blas")
            _limited = True


def single_blas_thread(func: Callable[P, R]) -> Callable[P, R]:
    """Decorator: make sure BLAS runs on one thread before ``func`` computes."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        limit_blas_to_one_thread()
        return func(*args, **kwargs)

    return wrapper
