"""Progress display, the one definition of it: training, evaluation and the ``eval/`` scripts
all report through :class:`Progress`.

On a TTY, a tqdm bar that never runs past its total; elsewhere (``| tee``, nohup, CI logs) a
status line every :data:`DEFAULT_INTERVAL_S` seconds (:data:`INTERVAL_ENV` sets another, 0 a
line at every update), written from :meth:`Progress.update` (no thread), and a final line at
:meth:`Progress.close`:

>>> import io
>>> out, now = io.StringIO(), [0.0]
>>> with Progress(4, "demo", stream=out, interval_s=1.0, clock=lambda: now[0]) as p:
...     for _ in range(4):
...         now[0] += 0.5
...         p.update()
>>> print(out.getvalue(), end="")
demo: 2/4 steps (50%), 2.0 steps/s, elapsed 0:01, ETA 0:01
demo: done 4/4 steps in 0:02 (2.0 steps/s)
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sized
from types import TracebackType
from typing import TextIO, TypeVar

from tqdm import tqdm

INTERVAL_ENV = "DG_ENV_PROGRESS_INTERVAL"
"""Environment variable: seconds between two status lines when the stream is not a TTY."""
DEFAULT_INTERVAL_S = 5.0
"""Seconds between two status lines when :data:`INTERVAL_ENV` is not set."""

T = TypeVar("T")


def interval_from_env() -> float:
    """Seconds between status lines: :data:`INTERVAL_ENV` if set, else the default.

    Raises
    ------
    ValueError
        If the variable is not a number of seconds ≥ 0 (naming it).
    """
    text = os.environ.get(INTERVAL_ENV, "").strip()
    if not text:
        return DEFAULT_INTERVAL_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value >= 0 or math.isinf(value):
        raise ValueError(f"{INTERVAL_ENV}={text!r}: expected a number of seconds >= 0")
    return value


def format_duration(seconds: float) -> str:
    """``M:SS`` below an hour, else ``H:MM:SS``; ``?`` when unknown.

    >>> format_duration(75.4), format_duration(3725), format_duration(math.inf)
    ('1:15', '1:02:05', '?')
    """
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    minutes, secs = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def format_rate(rate: float, unit: str) -> str:
    """``420 steps/s`` (one decimal below 10/s), ``3.2 s/scenario`` below 1/s, ``?`` unknown.

    >>> format_rate(419.6, "step"), format_rate(2.25, "step"), format_rate(0.25, "scenario")
    ('420 steps/s', '2.2 steps/s', '4.0 s/scenario')
    """
    if not math.isfinite(rate) or rate <= 0:
        return f"? {unit}s/s"
    if rate < 1:
        return f"{1 / rate:.1f} s/{unit}"
    return f"{rate:.1f} {unit}s/s" if rate < 10 else f"{rate:.0f} {unit}s/s"


def _is_tty(stream: TextIO) -> bool:
    """A TTY that is not zero columns wide (a pseudo-terminal nobody sized: tqdm draws nothing)."""
    try:
        if not stream.isatty():
            return False
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False
    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, OSError, ValueError):  # no file descriptor: trust isatty
        return True


class Progress:
    """Progress of ``total`` units of work, started at ``initial`` (a resumed run).

    Parameters
    ----------
    total : int
        Units of work counted from 0 (``initial`` included); the count is clamped to it.
    desc, unit : str
        What is measured (``train``), the start of every line; the unit counted (``step``).
    initial : int
        Units done before this session: the count starts there, the rate and ETA count since.
    enabled : bool
        False: show nothing (every method is a no-op).
    stream : TextIO or None
        Where to write; None: ``sys.stderr`` (as it is when the object is made).
    interval_s : float or None
        Seconds between status lines off a TTY; None: :func:`interval_from_env`.
    clock : callable
        Monotonic seconds (injectable for tests), for elapsed, rate and ETA.
    tty : bool or None
        Force the bar (True) or the status lines (False); None: ``stream.isatty()``.
    """

    def __init__(
        self,
        total: int,
        desc: str = "",
        unit: str = "step",
        *,
        initial: int = 0,
        enabled: bool = True,
        stream: TextIO | None = None,
        interval_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        tty: bool | None = None,
    ) -> None:
        self.total = max(int(total), 0)
        self.desc, self.unit = desc, unit
        self.initial = min(max(int(initial), 0), self.total)
        self.n = self.initial
        self.extra: str | None = None
        self.enabled = enabled
        self.stream: TextIO = sys.stderr if stream is None else stream
        self.interval_s = interval_from_env() if interval_s is None else float(interval_s)
        self.clock = clock
        self.tty = _is_tty(self.stream) if tty is None else tty
        self.closed = not enabled
        self._start = self._last = clock()
        self._bar: tqdm[None] | None = None
        if enabled and self.tty:
            self._bar = tqdm(
                total=self.total,
                initial=self.initial,
                desc=desc,
                unit=unit,
                file=self.stream,
                dynamic_ncols=True,
            )

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.update_to(self.n + n)

    def update_to(self, done: int) -> None:
        """``done`` units done in all (clamped to ``[initial, total]``); a status line if due."""
        if self.closed:
            return
        done = min(max(int(done), self.initial), self.total)
        if self._bar is not None:
            if done > self.n:
                self._bar.update(done - self.n)
            self.n = done
            return
        self.n = done
        now = self.clock()
        if done < self.total and now - self._last >= self.interval_s:
            self._last = now
            self._write(self.status_line(now))

    def set_extra(self, text: str | None) -> None:
        """A field shown after the counts (the current item, the latest evaluation); None: none."""
        if self.closed or text == self.extra:
            return
        self.extra = text
        if self._bar is not None:
            self._bar.set_postfix_str(text or "", refresh=False)

    def rate(self, now: float) -> float:
        """Units per second since the start (this session's units only); NaN before any."""
        elapsed = now - self._start
        done = self.n - self.initial
        return done / elapsed if elapsed > 0 and done > 0 else math.nan

    def status_line(self, now: float) -> str:
        """``desc: n/total units (p%), rate, elapsed …, ETA … | extra``."""
        rate = self.rate(now)
        eta = (self.total - self.n) / rate if math.isfinite(rate) else math.nan
        pct = 100 * self.n / self.total if self.total else 100.0
        line = (
            f"{self.desc}: {self.n}/{self.total} {self.unit}s ({pct:.0f}%), "
            f"{format_rate(rate, self.unit)}, elapsed {format_duration(now - self._start)}, "
            f"ETA {format_duration(eta)}"
        )
        return line + (f" | {self.extra}" if self.extra else "")

    def final_line(self, now: float) -> str:
        """``desc: done n/total units in … (rate) | extra`` (``stopped at`` short of the total)."""
        what = "done" if self.n >= self.total else "stopped at"
        line = (
            f"{self.desc}: {what} {self.n}/{self.total} {self.unit}s in "
            f"{format_duration(now - self._start)} ({format_rate(self.rate(now), self.unit)})"
        )
        return line + (f" | {self.extra}" if self.extra else "")

    def close(self) -> None:
        """End the display: close the bar, or write the final line (once)."""
        if self.closed:
            return
        self.closed = True
        if self._bar is not None:
            self._bar.close()
        else:
            self._write(self.final_line(self.clock()))

    def _write(self, line: str) -> None:
        self.stream.write(line + "\n")
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def track(
    items: Iterable[T],
    desc: str = "",
    unit: str = "item",
    *,
    total: int | None = None,
    enabled: bool = True,
    stream: TextIO | None = None,
) -> Iterator[T]:
    """Yield ``items``, one unit of :class:`Progress` after each, closed when the loop ends or is
    left; ``total`` defaults to ``len(items)`` (``TypeError`` for items without one)."""
    if total is None:
        if not isinstance(items, Sized):
            raise TypeError("track: give total= for items without a len()")
        total = len(items)
    with Progress(total, desc, unit, enabled=enabled, stream=stream) as progress:
        for item in items:
            yield item
            progress.update()
