"""Work that this thread runs alone, with a second thread joining whenever another core falls idle.

Why: during the shared pass one core decodes the photos and the other folds
them.  Whenever the fold is the slower of the two, the decoding process
fills every slot it may and waits: on the 8-megapixel × 60 stack a PTM
encode's last block of ten photos, and the tail of most others, folded on
one core with the other idle.  A block's fold splits into runs of pixels
that are independent of one another, so a second thread takes runs
while the decoder waits and stops taking them as soon as it decodes again
(a fold of ten 8-megapixel photos took 0.60 s on one thread and 0.32 s on
two, on the idle 2-core VM).  The runs are the same whichever thread folds
them, so the sums are the same bytes.
"""
from __future__ import annotations

import itertools
import threading
from typing import Callable, Sequence

# How often the second thread asks whether the core is idle (seconds): a run of a block's fold takes some 40 ms.
POLL_SECONDS = 0.002


def share_with_idle_core(tasks: Sequence[Callable[[], None]], idle: Callable[[], bool] | None) -> None:
    """Run every callable of ``tasks`` once, in order on this thread, and on a second thread whenever ``idle()``.

    ``idle`` says whether another core is free now (None, or fewer than two
    tasks: everything runs on this thread).  The tasks must be independent
    and release the GIL for the second thread to gain anything (compiled
    nogil loops, BLAS).  Returns when all have run; the first exception
    raised by either thread is raised here, after the other has stopped.
    """
    if idle is None or len(tasks) < 2:
        for task in tasks:
            task()
        return
    taken = itertools.count()  # next() on a count is atomic under the GIL: each index is taken once
    finished = threading.Event()
    failures: list = []

    def take() -> int | None:
        index = next(taken)
        return index if index < len(tasks) and not failures else None

    def helper() -> None:
        try:
            while not finished.is_set():
                if not idle():
                    finished.wait(POLL_SECONDS)
                    continue
                index = take()
                if index is None:
                    return
                tasks[index]()
        except BaseException as error:  # noqa: BLE001 - re-raised on the calling thread
            failures.append(error)

    thread = threading.Thread(target=helper, name="scml-idle-core", daemon=True)
    thread.start()
    try:
        while (index := take()) is not None:
            tasks[index]()
    finally:
        finished.set()
        thread.join()
    if failures:
        raise failures[0]


def run_boundaries(length: int, granule: int, runs: int) -> list[tuple[int, int]]:
    """``runs`` (or fewer) consecutive (start, stop) ranges covering [0, length), each start a multiple of
    ``granule`` (≥ 1): the split of a block's values into independent runs."""
    per_run = max(granule, -(-length // max(1, runs) // granule) * granule)
    return [(start, min(length, start + per_run)) for start in range(0, length, per_run)]

