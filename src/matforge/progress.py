"""The one progress display of matforge: a rich bar with count, rate, elapsed time and ETA.

Every long loop (training, synthesis tiles, bench cases, folder batches) shows the same columns;
callers pass a title, whether it is enabled, and optional per-task fields shown at the end (e.g. the
latest losses). Disabled, it still works as a context manager and accepts updates, so loops need no
branches.
"""

from __future__ import annotations


def progress_bar(title: str, *, enabled: bool = True, fields: tuple[str, ...] = (), console=None, transient=False):
    """A ``rich.progress.Progress`` with the standard columns; ``fields`` name task fields shown after the ETA."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task) -> Text:
            return Text(f"{task.speed:.2f} it/s" if task.speed else "-- it/s")

    columns = [TextColumn(f"[bold]{title}"), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               Rate(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]
    columns += [TextColumn("{task.fields[%s]}" % f) for f in fields]
    kwargs = {"console": console} if console is not None else {}
    return Progress(*columns, disable=not enabled, transient=transient, **kwargs)
