"""Keep the memory's numerics on one BLAS thread.

Its matrices are tiny (D x D covariances, products of a few hundred rows), so OpenBLAS
threads only add synchronisation: on this 2-core machine under load a training fold ran 3x
slower with two BLAS threads than with one. The limit is applied around each public call
and restored afterwards, so the host process keeps its own setting.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

P = ParamSpec("P")
R = TypeVar("R")
_controller: ThreadpoolController | None = None


def single_blas_thread(func: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run ``func`` with BLAS limited to one thread."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        global _controller
        if _controller is None:  # created lazily: scanning loaded libraries is not import-time work
            _controller = ThreadpoolController()
        with _controller.limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper
