"""
One range reading, as every source gives it and every consumer takes it.

A ``sensor_msgs/Range`` on a sonar topic (the node, a bag), one transducer's
point of a RosAria cloud, one value of a p2os ``SonarArray`` and one ray of
the simulator all become a :class:`Reading`: the transducer's index in the
ring, the header stamp in integer nanoseconds (so that the node and the
offline replay compute the same seconds from it) and the four numbers of a
Range message. :meth:`Mapper.add_reading <dyngrid_ros.core.mapper.Mapper.add_reading>`
takes it as it is.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ['Reading']


class Reading(NamedTuple):
    """
    One transducer's range reading, as a ``sensor_msgs/Range`` carries it (REP 117).

    :ivar sensor: Index of the transducer in the ring.
    :ivar stamp_ns: Header stamp (integer nanoseconds).
    :ivar range_: Range (m): ``+inf`` for no echo, ``-inf`` for an object too close.
    :ivar field_of_view: Opening angle of the cone (rad).
    :ivar min_range: Smallest range the sensor measures (m).
    :ivar max_range: Largest range the sensor measures (m).

    """

    sensor: int
    stamp_ns: int
    range_: float
    field_of_view: float
    min_range: float
    max_range: float

    @property
    def stamp(self) -> float:
        """Give the stamp in seconds, as the mapper computes it."""
        return self.stamp_ns * 1e-9
