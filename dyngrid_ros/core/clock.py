"""
Header stamps against the receive time: a robot whose clock is set apart.

The mapper places every reading by its header stamp on the odometry of the
same source, so the stamps need only agree with each other. The one check
against another clock is the odometry's: a stamp more than
:data:`~dyngrid_ros.core.mapper.ODOM_FUTURE_LIMIT` after the receive time (the
node's clock; offline, the bag's log time) is refused, since accepting it would
make every later message look out of order. A robot whose computer has no
time synchronisation stamps everything minutes or hours away from the
recorder's clock, by the same amount for every message: then that check
refuses every message and the map stays empty.

:class:`ClockOffset` tells such a *steady offset* apart from a stamp that jumps
or drifts. It watches ``header stamp - receive time`` of the odometry: when
:data:`SETTLE_COUNT` messages in a row agree within :data:`OFFSET_SPREAD`, their
median is the source's offset, settled once for good. From then on the check
compares a stamp with ``receive time + offset``: the source maps on its own
stamps, and a stamp that leaves the settled offset by more than the limit is
refused and counted as before. An offset under :data:`OFFSET_MIN` is
transport delay, not a clock of its own, and is not reported.

The modes (``--clock`` of the offline tools): ``auto`` as above; ``header``
trusts the stamps (no check against the receive time at all); ``receive``
checks against the receive time as it is (no offset).
"""

from __future__ import annotations

import math
import statistics

__all__ = ['CLOCK_MODES', 'ClockOffset', 'OFFSET_MIN', 'OFFSET_SPREAD', 'SETTLE_COUNT']

#: ``--clock`` choices; the first is the default.
CLOCK_MODES = ('auto', 'header', 'receive')
#: Messages in a row whose offsets agree settle the offset.
SETTLE_COUNT = 5
#: How far (s) those offsets may spread: more is a jump or a drift, not an offset.
OFFSET_SPREAD = 0.5
#: Offsets (s) this small are transport delay: not reported, not applied.
OFFSET_MIN = 1.0


class ClockOffset:
    """
    The steady offset of one source's header stamps from the receive time.

    :param mode: One of :data:`CLOCK_MODES`.
    :param source: What the stamps come from (a topic), for :meth:`describe`.
    :param receiver: What the receive time is (``the bag's time``, ``the node's
        clock``), for :meth:`describe`.

    :ivar offset: The settled offset (s; stamp minus receive time), 0 until
        settled or when under :data:`OFFSET_MIN`.
    :ivar settled: Whether the offset is settled (always, for ``header`` and
        ``receive``).

    """

    def __init__(self, mode: str = 'auto', *, source: str = 'the odometry',
                 receiver: str = 'the receive time') -> None:
        if mode not in CLOCK_MODES:
            raise ValueError(f'clock mode {mode!r} is not one of {", ".join(CLOCK_MODES)}')
        self.mode = mode
        self.source = source
        self.receiver = receiver
        self.offset = 0.0
        self.settled = mode != 'auto'
        self._recent: list[float] = []

    def observe(self, stamp: float, receive: float) -> bool:
        """
        Take one message's header stamp and receive time (s) into the estimate.

        :returns: True for the message that settles an offset of at least
            :data:`OFFSET_MIN` (the caller says so, once).
        """
        if self.settled:
            return False
        difference = stamp - receive
        if not math.isfinite(difference):
            self._recent.clear()
            return False
        recent = self._recent
        recent.append(difference)
        del recent[:-SETTLE_COUNT]
        if len(recent) < SETTLE_COUNT or max(recent) - min(recent) > OFFSET_SPREAD:
            return False
        self.settled = True
        offset = statistics.median(recent)
        if abs(offset) < OFFSET_MIN:
            return False
        self.offset = offset
        return True

    def clock(self, receive: float | None) -> float | None:
        """Give the clock to check a stamp received at ``receive`` against (None: no check)."""
        if receive is None or self.mode == 'header':
            return None
        return receive + self.offset

    def describe(self) -> str:
        """Say the settled offset in one line (empty when there is none to report)."""
        if not self.offset:
            return ''
        way = 'ahead of' if self.offset > 0 else 'behind'
        return (f'clock: the header stamps of {self.source} are {abs(self.offset):.3f} s {way} '
                f'{self.receiver}, steadily ({SETTLE_COUNT} messages in a row within '
                f'{OFFSET_SPREAD:g} s): mapping on the stamps')
