"""A progress bar on stderr driven by ``progress(done_now, total)`` callbacks."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

from tqdm import tqdm


@contextmanager
def progress_bar(desc: str, unit: str) -> Iterator[Callable[[int, int], None]]:
    """A tqdm bar (rate in ``unit``/s; off when stderr is not a terminal) and its callback:
    ``callback(done, total)`` adds ``done`` and sets the total when it changes (a new batch of
    work restarts the count)."""
    with tqdm(desc=desc, unit=unit, leave=False, disable=None) as bar:
        def progress(done: int, total: int) -> None:
            if bar.total != total:
                bar.reset(total=total)
            bar.update(done)

        yield progress
