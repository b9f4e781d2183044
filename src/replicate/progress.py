"""Progress bars that read well in a notebook, a terminal and a CI log.

:func:`progress_bar` takes :class:`tqdm.tqdm`'s arguments. By default it returns a
``tqdm.auto`` bar (a widget in JupyterLab, an in-place bar in a terminal). With the environment
variable ``REPLICATE_PROGRESS=plain`` (``python -m replicate.pipeline`` sets it for the kernels it
starts) it returns a plain ``tqdm`` that writes one line per refresh, each starting with
:data:`PREFIX`, never a carriage return, at most every ``REPLICATE_PROGRESS_INTERVAL`` seconds
(default :data:`DEFAULT_INTERVAL`) and at least that often while the bar is open, even when
nothing advanced (so a slow step still shows that the run is alive). Every line carries the
description, n / total, rate, elapsed time, ETA and the postfix (loss, learning rate, ...);
the bar's last state is always printed when it closes, and ``bar.write(message)`` prints the
message as a progress line as well. ``REPLICATE_PROGRESS=off`` disables bars.
"""

from __future__ import annotations

import os
import re
import sys
import threading
import weakref
from typing import Any, TextIO

from tqdm.std import tqdm as std_tqdm

__all__ = [
    "DEFAULT_INTERVAL",
    "PREFIX",
    "LineWriter",
    "PlainBar",
    "interval",
    "mode",
    "progress_bar",
]

#: Every plain progress line starts with this (the pipeline forwards such lines to its output).
PREFIX = "[progress] "
#: Seconds between two plain lines of one bar, unless ``REPLICATE_PROGRESS_INTERVAL`` says.
DEFAULT_INTERVAL = 20.0

_CONTROL = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # tqdm's cursor moves (nested bars)


def mode() -> str:
    """``"plain"``, ``"off"`` or ``"auto"``, from ``REPLICATE_PROGRESS``."""
    value = os.environ.get("REPLICATE_PROGRESS", "").strip().lower()
    return value if value in ("plain", "off") else "auto"


def interval() -> float:
    """Seconds between plain progress lines, from ``REPLICATE_PROGRESS_INTERVAL``."""
    raw = os.environ.get("REPLICATE_PROGRESS_INTERVAL", "")
    try:
        value = float(raw) if raw.strip() else DEFAULT_INTERVAL
    except ValueError:
        message = f"REPLICATE_PROGRESS_INTERVAL={raw!r} is not a number of seconds"
        raise ValueError(message) from None
    return max(value, 0.0)


class LineWriter:
    """A file for tqdm that turns its in-place updates into whole lines: every piece of text
    between carriage returns / newlines that is not blank becomes ``PREFIX + piece + "\\n"``.
    Writes to ``file``, or to the ``sys.stderr`` of the moment when ``file`` is None."""

    def __init__(self, file: TextIO | None = None) -> None:
        self.file = file

    def _target(self) -> TextIO:
        return self.file if self.file is not None else sys.stderr

    def write(self, text: str) -> int:
        pieces = (p.strip() for p in re.split(r"[\r\n]", _CONTROL.sub("", text)))
        lines = "".join(f"{PREFIX}{p}\n" for p in pieces if p)
        if lines:
            self._target().write(lines)
        return len(text)

    def flush(self) -> None:
        getattr(self._target(), "flush", lambda: None)()


class PlainBar(std_tqdm):
    """A plain tqdm (see the module's docstring) with a heartbeat: a daemon thread refreshes the
    line when ``heartbeat`` seconds passed without one. Setting the postfix or the description
    prints nothing by itself (tqdm's default would print a line each time)."""

    def __init__(self, *args: Any, heartbeat: float = DEFAULT_INTERVAL, **kwargs: Any) -> None:
        self._closed = threading.Event()
        super().__init__(*args, **kwargs)
        if not self.disable and heartbeat > 0:
            threading.Thread(
                target=PlainBar._beat,
                args=(weakref.ref(self), self._closed, heartbeat),
                name="progress-heartbeat",
                daemon=True,
            ).start()

    @staticmethod
    def _beat(ref: weakref.ref[PlainBar], closed: threading.Event, every: float) -> None:
        # A weak reference: a bar left open (an exception) is collected, and closed, as usual.
        last_beat = 0.0
        wait = every
        while not closed.wait(max(0.05, wait)):
            bar = ref()
            if bar is None or bar.disable:
                return
            now = bar._time()
            if now - max(bar.last_print_t, last_beat) >= every:
                with bar._lock:
                    bar._count_since_last_print(now)
                    bar.refresh(nolock=True)
                last_beat = now
            wait = max(bar.last_print_t, last_beat) + every - bar._time()
            del bar

    def _count_since_last_print(self, now: float) -> None:
        """What ``tqdm.update`` does when it prints: the steps since the last printed line, over
        the time since it, go into the smoothed rate, and that line becomes the last one. A beat
        that finds no new step leaves the last line as it is, so the stall's time counts in the
        rate (and the ETA) of the next line that has steps: a beat that moved ``last_print_t``
        alone would freeze the rate at its first value whenever it wins the race with ``update``
        (a step shorter than the interval, as in training)."""
        dn = self.n - self.last_print_n
        dt = now - self.last_print_t
        if dn <= 0:
            return
        if self.smoothing and dt > 0:
            self._ema_dn(dn)
            self._ema_dt(dt)
        self.last_print_n = self.n
        self.last_print_t = now

    def close(self) -> None:
        self._closed.set()
        super().close()

    @classmethod
    def write(cls, s: str, file: TextIO | None = None, end: str = "\n", nolock: bool = False):
        """``tqdm.write``: a message without a ``file`` becomes a progress line too."""
        super().write(s, file=LineWriter() if file is None else file, end=end, nolock=nolock)

    # A new postfix or description shows on the next line, never as a line of its own.
    def set_postfix(self, ordered_dict=None, refresh=True, **kwargs: Any) -> None:
        super().set_postfix(ordered_dict, refresh=False, **kwargs)

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        super().set_postfix_str(s, refresh=False)

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        super().set_description(desc, refresh=False)

    def set_description_str(self, desc: str | None = None, refresh: bool = True) -> None:
        super().set_description_str(desc, refresh=False)


def progress_bar(**kwargs: Any) -> std_tqdm:
    """A tqdm bar made with ``kwargs``: ``tqdm.auto`` by default, plain lines when
    ``REPLICATE_PROGRESS=plain``, disabled when ``REPLICATE_PROGRESS=off`` (module docstring)."""
    chosen = mode()
    if chosen == "off":
        kwargs["disable"] = True
    if chosen != "plain":
        from tqdm.auto import tqdm

        return tqdm(**kwargs)
    every = interval()
    kwargs["file"] = LineWriter(kwargs.get("file"))
    kwargs.update(
        mininterval=every,
        maxinterval=max(every, kwargs.get("maxinterval", 0) or 0),
        miniters=1,  # check the clock at every update, so a slow phase still prints on time
        ascii=True,
        leave=True,  # every line of a log stays: print the last state too
        dynamic_ncols=False,
    )
    return PlainBar(heartbeat=every, **kwargs)
