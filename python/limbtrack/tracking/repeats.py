"""Notes that repeat, said in full the first few times and then counted: a recording or a
stream that goes wrong at every sample would otherwise bury everything else on standard
error under a line per sample."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["IN_FULL", "Repeats"]

#: Notes of one kind said in full before the rest are counted.
IN_FULL = 3


@dataclass
class _Kind:
    total: int = 0
    said: int = 0
    held: int = 0
    first: str = ""
    last: str = ""
    #: When the kind's last line was said, and when its last note came, on the clock of
    #: :class:`Repeats`.
    since: float = -math.inf
    latest: float = -math.inf


class Repeats:
    """Notes through ``say``, each of a kind, with where it is (a line, a time): the first
    :data:`IN_FULL` of a kind in full, the rest counted into one line, ``<kind> N more
    times, from <where> to <where>``, said by :meth:`close`.

    With ``interval`` (s), for a stream that has no end to wait for, the count is said as
    soon as a note of its kind comes that long after the kind's last line; after a kind has
    been quiet that long, its count is said and its next note in full. Without it the lines
    do not depend on how fast the notes come: a file's notes are the same on any machine.
    """

    def __init__(self, say: Callable[[str], None], interval: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._say = say
        self._interval = math.inf if interval is None else interval
        self._clock = clock if interval is not None else (lambda: 0.0)
        self._kinds: dict[str, _Kind] = {}

    def __call__(self, kind: str, message: str, where: str) -> None:
        k = self._kinds.setdefault(kind, _Kind())
        now = self._clock()
        k.total += 1
        if now - k.latest >= self._interval:
            # Quiet that long: what is counted is said, and this note in full.
            if k.held:
                self._count(kind, k, now)
            k.said = 0
        k.latest = now
        if k.said < IN_FULL and not k.held:
            k.said += 1
            k.since = now
            self._say(message)
            return
        if not k.held:
            k.first = where
        k.held += 1
        k.last = where
        if now - k.since >= self._interval:
            self._count(kind, k, now)

    def count(self, kind: str) -> int:
        """How many notes of ``kind`` have come, said or counted."""
        k = self._kinds.get(kind)
        return 0 if k is None else k.total

    def close(self) -> None:
        """Say what is counted and not yet said."""
        for kind, k in self._kinds.items():
            if k.held:
                self._count(kind, k, self._clock())

    def _count(self, kind: str, k: _Kind, now: float) -> None:
        span = f"at {k.first}" if k.held == 1 else f"from {k.first} to {k.last}"
        self._say(f"{kind} {k.held} more time{'s' if k.held > 1 else ''}, {span}")
        k.held = 0
        k.since = now
