"""
Progress on stderr through tqdm: a live bar on a terminal, one line per stage otherwise.

A log file or a pipe gets no carriage returns: each new stage is one line in the bar's own
format, so a captured run still shows what happened and when.
"""
from __future__ import annotations

import shutil
import sys
import time

from tqdm import tqdm

WIDTH = 30
COUNTS = '[{bar:%d}] {n_fmt}/{total_fmt} {elapsed}  {desc}' % WIDTH
PERCENT = '[{bar:%d}] {percentage:3.0f} %% {elapsed}  {desc}' % WIDTH
ASCII = '.#'   # the empty and the full cell, as the hand-written bars drew them


class StageProgress:
    """``update(done, total, text)`` as work goes on; ``close()`` at the end."""

    def __init__(self, quiet: bool = False, stream=None, bar_format: str = COUNTS):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, 'isatty', None)
        self.tty = bool(isatty and isatty())
        self.bar_format = bar_format
        self._bar = None
        self._stage = None
        self._t0 = time.monotonic()

    def update(self, done, total, text: str, stage=None, elapsed_s: float | None = None):
        """
        Show ``done`` of ``total`` and ``text``.

        Off a terminal a line is printed only when ``stage`` (default: ``text``) differs
        from the last one printed; ``elapsed_s`` (default: since the start) goes in it.
        """
        if self.quiet:
            return
        if self.tty:
            if self._bar is None:
                # A terminal that reports no size (0 x 0, e.g. script(1) without one) would
                # get an empty bar, and tqdm hides a bar below the last row.
                size = shutil.get_terminal_size((100, 24))
                self._bar = tqdm(total=total, file=self.stream, bar_format=self.bar_format,
                                 ascii=ASCII, ncols=size.columns, nrows=size.lines,
                                 leave=True)
            self._bar.total = total
            self._bar.n = done
            self._bar.set_description_str(text, refresh=False)
            self._bar.refresh()
            return
        key = text if stage is None else stage
        if key == self._stage:
            return
        self._stage = key
        if elapsed_s is None:
            elapsed_s = time.monotonic() - self._t0
        line = tqdm.format_meter(done, total, elapsed_s, ascii=ASCII, prefix=text,
                                 bar_format=self.bar_format)
        print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
