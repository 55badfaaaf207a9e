"""A one-line progress bar on stderr: done/total, the current label, rate and time to go."""

from __future__ import annotations

import sys
import time


class Progress:
    """Drawn on terminals only (a log file gets no carriage returns); ``already`` counts work
    done before this process started (a resumed campaign), which the rate leaves out."""

    def __init__(self, total: int, enabled: bool, already: int = 0) -> None:
        self.total, self.done, self.enabled = total, already, enabled
        self._already = already
        self.start = time.monotonic()
        self.failed = 0
        self._draw("")

    def advance(self, label: str, ok: bool) -> None:
        """One more done; ``ok``: it landed."""
        self.done += 1
        self.failed += 0 if ok else 1
        self._draw(label)

    def _draw(self, label: str) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        elapsed = time.monotonic() - self.start
        new = self.done - self._already
        rate = new / elapsed if elapsed > 0 and new > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:5.0f} s" if rate > 0 else "    ? s"
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
            f"{label:<16} not landed: {self.failed}  {elapsed:5.0f} s  "
            f"{60 * rate:5.1f}/min  ETA {eta}"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
