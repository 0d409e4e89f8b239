"""Progress on stderr for long runs: one line rewritten in place on a terminal.

Silent for runs that end within ``QUIET_SECONDS``, so quick commands print nothing
extra; on a non-terminal (a log file, CI) it prints a plain line now and then.
"""
from __future__ import annotations

import sys
import time

QUIET_SECONDS = 2.0     # say nothing for work shorter than this
PLAIN_INTERVAL = 5.0    # seconds between lines when stderr is not a terminal


class Progress:
    """Callable ``progress(done, total)``, e.g. simulated seconds; ``close()`` ends the line."""

    def __init__(self, label: str, unit: str = "s", stream=None):
        self.label, self.unit = label, unit
        self.stream = stream or sys.stderr
        self.start = time.monotonic()
        self.last = 0.0
        self.shown = False
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def __call__(self, done: float, total: float) -> None:
        now = time.monotonic()
        elapsed = now - self.start
        if elapsed < QUIET_SECONDS:
            return
        if not self.tty and self.shown and now - self.last < PLAIN_INTERVAL and done < total:
            return
        self.last = now
        pct = 100.0 * done / total if total else 100.0
        text = f"{self.label}: {done:.4g}/{total:.4g} {self.unit} ({pct:3.0f}%, {elapsed:.1f} s)"
        self.stream.write(("\r" + text) if self.tty else (text + "\n"))
        self.stream.flush()
        self.shown = True

    def note(self, message: str) -> None:
        """A one-off message (e.g. "compiling ...") on its own line."""
        self.close()
        self.stream.write(f"{message}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        self.shown = False
