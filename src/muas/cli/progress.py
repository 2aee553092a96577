"""Progress bars for long work: rich on a terminal, silent otherwise."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

Advance = Callable[..., None]
"""``advance(n=1, status=None)``: n more items done, and an optional status text."""


@contextmanager
def progress_bar(description: str, total: int | None) -> Iterator[Advance]:
    """A bar on stderr while the block runs; yields ``advance(n=1, status=None)``.

    The bar is drawn only when stderr is a terminal, so logs and CI output stay clean.
    """
    console = Console(stderr=True)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[status]}"),
        console=console,
        disable=not sys.stderr.isatty(),
        transient=False,
    ) as progress:
        task = progress.add_task(description, total=total, status="")

        def advance(n: int = 1, status: str | None = None) -> None:
            if status is not None:
                progress.update(task, status=status)
            progress.advance(task, n)

        yield advance
