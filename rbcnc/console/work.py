"""The console's heavy page work in a bounded pool of its own, apart from Stop.

A check, a simulation, a plot or a curve fit takes tens to hundreds of
milliseconds of Python.  Run in the event loop's default thread pool, enough
of them at once (a page reloaded, a script hammering ``verify.svg``) once
queued the console's Stop behind them for seconds, and their threads competed
with the run's own thread for the interpreter.  Here they take their turn in
``workers`` threads, at most ``waiting`` more queue behind those, and past
that a page answers 503 at once.  Stop, Continue and the live run's state
never enter this pool: they are answered on the event loop itself.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")

WORKERS = 2  # one per core of a shop-floor PC; the run's thread keeps the interpreter often enough
WAITING = 8  # queued behind them; more than this and the console says it is busy


class Busy(RuntimeError):
    """The pool is full: the page is answered 503 with Retry-After."""


class HeavyWork:
    def __init__(self, workers: int = WORKERS, waiting: int = WAITING) -> None:
        self.executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="rbcnc-page")
        self.limit = workers + waiting
        self.pending = 0  # only touched on the event loop's thread

    async def run(self, func: Callable[..., T], *args: Any) -> T:
        if self.pending >= self.limit:
            raise Busy(f"the console is busy with {self.pending} pages: try again in a moment")
        self.pending += 1
        try:
            return await asyncio.get_running_loop().run_in_executor(self.executor, func, *args)
        finally:
            self.pending -= 1

    def shutdown(self) -> None:
        self.executor.shutdown(wait=False, cancel_futures=True)
