"""Late inputs and jumps back in time, for the nodes that match their inputs by header stamp."""

from __future__ import annotations

import enum

# Older inputs in a row (about a second of frames) that mean the stamps jumped back (a bag
# replayed again, a restarted simulator, one frame stamped far ahead) rather than arrived late.
RESTART_AFTER = 30


class Arrival(enum.Enum):
    NEW = "new"  # newer than the last stamp used: use it
    LATE = "late"  # not newer: drop it
    JUMPED_BACK = "jumped back"  # the stamps went back for good: reset() and start over


class StampOrder:
    """Sorts each input's stamp against the last stamp used (any ordered type: seconds, or
    ``(sec, nanosec)`` for exact comparison).

    An input repeating the last stamp (a paused camera re-sending its frame) is late but no
    sign of a jump back: only strictly older stamps count towards ``restart_after``.
    """

    def __init__(self, restart_after: int = RESTART_AFTER) -> None:
        self.restart_after = restart_after
        self.last = None
        self._older_in_a_row = 0

    def arrived(self, stamp) -> Arrival:
        if self.last is None or stamp > self.last:
            self._older_in_a_row = 0
            return Arrival.NEW
        self._older_in_a_row += stamp < self.last
        if self._older_in_a_row < self.restart_after:
            return Arrival.LATE
        self._older_in_a_row = 0
        return Arrival.JUMPED_BACK

    def used(self, stamp) -> None:
        self.last = stamp

    def reset(self) -> None:
        """Forget the last stamp: the next input is new whatever its stamp."""
        self.last = None
        self._older_in_a_row = 0
