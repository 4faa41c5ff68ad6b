"""Progress on long commands: a tqdm bar on stderr when stderr is a terminal, nothing otherwise.

The policy lives here, once: the commands that take long (``paper``, ``run --video``,
``render``, ``calibrate``, a campaign) show a bar while a person watches, and write nothing
when stderr is a file or a pipe, so logs and tests stay clean. The library functions take a
``progress`` argument with the signature of :func:`bar` and default to :func:`none`: called
from Python they are silent unless asked.

Use::

    from mujoco_rover import progress

    with progress.bar(total=len(items), desc="frames", unit="frame") as b:
        for item in items:
            ...
            b.update(1)
            b.set_postfix(stage="encode")

A bar has ``update(n=1)``, ``set_postfix(**values)`` and ``close()``, and is a context manager
(closed on exit). The bar is removed from the terminal when closed: the command prints its own
closing line with the elapsed time.
"""

from __future__ import annotations

import sys
from typing import Protocol

from tqdm import tqdm


class Bar(Protocol):
    """What a progress bar offers (a ``tqdm`` bar, drawn or not)."""

    def update(self, n: float = 1) -> object: ...
    def set_postfix(self, ordered_dict=None, refresh: bool = True, **values) -> None: ...
    def close(self) -> None: ...
    def __enter__(self) -> "Bar": ...
    def __exit__(self, *exc) -> object: ...


def shown(stream=None) -> bool:
    """Whether a bar is drawn on ``stream`` (default ``sys.stderr``): only on a terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):   # no isatty, or a closed file
        return False


def bar(total: float | None = None, desc: str | None = None, unit: str = "it") -> Bar:
    """A progress bar on stderr if stderr is a terminal, else one that draws nothing.

    Parameters
    ----------
    total : float, optional
        Units of work in all (None: unknown, the bar shows a count).
    desc : str, optional
        Label before the bar.
    unit : str
        Name of one unit of work ("frame", "run", "stage").
    """
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                dynamic_ncols=True, disable=not shown(sys.stderr))


def none(total: float | None = None, desc: str | None = None, unit: str = "it") -> Bar:
    """A bar that draws nothing (the library functions' default)."""
    return tqdm(total=total, desc=desc, unit=unit, disable=True)
