"""
Bag input and output without ROS: read any rosbag, write MCAP rosbag2 directories.

Reading goes through :class:`rosbags.highlevel.AnyReader`, so rosbag2 directories
(MCAP or sqlite3) and ROS 1 bags all work; messages of the standard types come
back as instances of the ``Stores.ROS2_JAZZY`` typestore's classes, the same
classes the builders below make. Writing goes through rosbags' rosbag2
``Writer``: a version 9 directory with MCAP storage, zstd chunk compression
and a ``metadata.yaml`` with offered QoS profiles, as ``ros2 bag record``
writes it, so ``ros2 bag play`` plays it. A bag is opened once for both its
summary and its messages with :func:`open_bag`.

Every problem with a bag (missing, not a bag, empty, truncated or corrupt, a
missing topic, a topic of the wrong type) raises :class:`BagError` with a
one-line message naming it.

Topic names are compared with a leading ``/`` added where missing (``odom`` and
``/odom`` are the same topic); yielded topic names are the bag's own (with the
``/``). Type names may be given as ``nav_msgs/msg/Odometry`` or
``nav_msgs/Odometry``.
"""

from __future__ import annotations

from contextlib import contextmanager
import math
import os
from pathlib import Path
import shutil
import struct
from typing import Any, Callable, Iterator, Mapping, Sequence
import uuid

from dyngrid_ros.core.ring import ring_order_key, ring_sorted
from dyngrid_ros.data_io.bagbase import (BagError, normalize_topic, normalize_type, OCCUPANCY_GRID,
                                         ODOMETRY, RANGE)
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import get_typestore, Stores

__all__ = [
    'Bag', 'BagError', 'BagWriter', 'FIELDS', 'MAP_QOS', 'OCCUPANCY_GRID', 'ODOMETRY', 'RANGE',
    'SENSOR_QOS', 'TYPESTORE', 'bag_info', 'grid_data_array', 'normalize_topic',
    'normalize_type', 'ns_to_stamp', 'occupancy_grid_msg', 'odometry_fields', 'odometry_msg',
    'open_bag', 'range_fields', 'range_msg', 'read_messages', 'stamp_to_ns',
]

#: The typestore every message of this package is built with and read into.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

_ZERO = QosTime(0, 0)
#: What a default rclpy publisher offers (reliable, volatile, keep last 10); the
#: sensor topics are recorded with it so both best-effort and reliable
#: subscribers match when the bag is played.
SENSOR_QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                 _ZERO, _ZERO, QosLiveliness.AUTOMATIC, _ZERO, False)
#: A map publisher's profile (reliable, transient local, depth 1, as nav2's).
MAP_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
              _ZERO, _ZERO, QosLiveliness.AUTOMATIC, _ZERO, False)
_QOS_BY_NAME = {'sensor': SENSOR_QOS, 'default': SENSOR_QOS, 'map': MAP_QOS}


# --------------------------------------------------------------------------- builders


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/msg/Time`` (e.g. ``msg.header.stamp``)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Any:
    """Build a ``builtin_interfaces/msg/Time`` from nanoseconds."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _Time(sec=sec, nanosec=nanosec)


_Time = TYPESTORE.types['builtin_interfaces/msg/Time']
_Header = TYPESTORE.types['std_msgs/msg/Header']
_Range = TYPESTORE.types[RANGE]
_Odometry = TYPESTORE.types[ODOMETRY]
_OccupancyGrid = TYPESTORE.types[OCCUPANCY_GRID]
_MapMetaData = TYPESTORE.types['nav_msgs/msg/MapMetaData']
_Pose = TYPESTORE.types['geometry_msgs/msg/Pose']
_PoseWithCovariance = TYPESTORE.types['geometry_msgs/msg/PoseWithCovariance']
_Twist = TYPESTORE.types['geometry_msgs/msg/Twist']
_TwistWithCovariance = TYPESTORE.types['geometry_msgs/msg/TwistWithCovariance']
_Point = TYPESTORE.types['geometry_msgs/msg/Point']
_Quaternion = TYPESTORE.types['geometry_msgs/msg/Quaternion']
_Vector3 = TYPESTORE.types['geometry_msgs/msg/Vector3']


def _header(stamp_ns: int, frame_id: str) -> Any:
    return _Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def range_msg(stamp_ns: int, frame_id: str, range_: float, fov: float, min_range: float,
              max_range: float, *, variance: float = 0.0) -> Any:
    """Build a ``sensor_msgs/msg/Range`` of an ultrasound sensor."""
    return _Range(header=_header(stamp_ns, frame_id), radiation_type=_Range.ULTRASOUND,
                  field_of_view=float(fov), min_range=float(min_range),
                  max_range=float(max_range), range=float(range_), variance=float(variance))


def _covariance(diagonal: Sequence[float]) -> np.ndarray:
    cov = np.zeros(36, dtype=np.float64)
    cov[::7] = diagonal
    return cov


_POSE_COV = _covariance([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-3])
_TWIST_COV = _covariance([1e-4, 1e6, 1e6, 1e6, 1e6, 1e-3])


def odometry_msg(stamp_ns: int, x: float, y: float, yaw: float, vx: float, wz: float,
                 frame: str = 'odom', child: str = 'base_link') -> Any:
    """Build a planar ``nav_msgs/msg/Odometry`` (pose in ``frame``, twist in ``child``)."""
    half = 0.5 * float(yaw)
    pose = _Pose(position=_Point(x=float(x), y=float(y), z=0.0),
                 orientation=_Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)))
    twist = _Twist(linear=_Vector3(x=float(vx), y=0.0, z=0.0),
                   angular=_Vector3(x=0.0, y=0.0, z=float(wz)))
    return _Odometry(header=_header(stamp_ns, frame), child_frame_id=child,
                     pose=_PoseWithCovariance(pose=pose, covariance=_POSE_COV.copy()),
                     twist=_TwistWithCovariance(twist=twist, covariance=_TWIST_COV.copy()))


def occupancy_grid_msg(stamp_ns: int, frame: str, origin_x: float, origin_y: float,
                       resolution: float, width: int, height: int, data_int8: Any, *,
                       map_load_ns: int | None = None) -> Any:
    """
    Build a ``nav_msgs/msg/OccupancyGrid``.

    ``data_int8`` is row-major (``data[row * width + col]``, row 0 at the lowest y),
    anything numpy turns into ``width * height`` int8 values. ``info.map_load_time``
    is ``map_load_ns`` (``stamp_ns`` when None).

    :raises ValueError: if the data does not hold ``width * height`` values.
    """
    data = np.ascontiguousarray(data_int8, dtype=np.int8).reshape(-1)
    if data.size != int(width) * int(height):
        raise ValueError(f'occupancy grid data has {data.size} values, expected '
                         f'{int(width) * int(height)} ({width} x {height})')
    origin = _Pose(position=_Point(x=float(origin_x), y=float(origin_y), z=0.0),
                   orientation=_Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    load = stamp_ns if map_load_ns is None else map_load_ns
    info = _MapMetaData(map_load_time=ns_to_stamp(load), resolution=float(resolution),
                        width=int(width), height=int(height), origin=origin)
    return _OccupancyGrid(header=_header(stamp_ns, frame), info=info, data=data.copy())


# --------------------------------------------------------------------------- reading


def _open_reader(path: Path) -> AnyReader:
    """Open ``path`` with AnyReader, turning every failure into one BagError line."""
    if not path.exists():
        raise BagError(f'bag not found: {path}')
    if path.is_dir():
        if not any(path.iterdir()):
            raise BagError(f'not a bag: {path} is an empty directory')
        if not (path / 'metadata.yaml').exists():
            raise BagError(f'not a bag: {path} has no metadata.yaml')
    elif path.suffix not in ('.bag', '.mcap', '.db3'):
        raise BagError(f'not a bag: {path} is a file that is not .mcap, .db3 or .bag')
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except BagError:
        raise
    except Exception as error:  # noqa: B902 - rosbags raises many kinds on bad files
        raise BagError(f'cannot read bag {path}: truncated or corrupt '
                       f'({_one_line(error)})') from None
    return reader


def _one_line(error: BaseException) -> str:
    text = ' '.join(str(error).split()) or type(error).__name__
    return text if len(text) <= 200 else text[:197] + '...'


def _select(reader: AnyReader, path: Path, topics: Mapping[str, str] | None,
            optional: Mapping[str, str] | None) -> list[Any]:
    """Check the expected topics and types; return the connections to read."""
    available: dict[str, list[Any]] = {}
    for connection in reader.connections:
        available.setdefault(connection.topic, []).append(connection)
    if topics is None and optional is None:
        return list(reader.connections)
    wanted: list[Any] = []
    for expected, required in ((topics or {}, True), (optional or {}, False)):
        for name, msgtype in expected.items():
            topic = normalize_topic(name)
            msgtype = normalize_type(msgtype)
            connections = available.get(topic)
            if not connections:
                if required:
                    have = ', '.join(ring_sorted(available)) or 'none'
                    raise BagError(f'bag {path} has no topic {topic} (topics: {have})')
                continue
            for connection in connections:
                if normalize_type(connection.msgtype) != msgtype:
                    raise BagError(f'topic {topic} has type {connection.msgtype}, '
                                   f'expected {msgtype}')
            wanted.extend(connections)
    return wanted


_NUMPY_BASE = {'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8,
               'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32,
               'uint32': np.uint32, 'int64': np.int64, 'uint64': np.uint64,
               'float32': np.float32, 'float64': np.float64}


def _default(desc: Any) -> Any:
    """Return a zero value for a field described by ``desc`` (one the source lacks)."""
    kind, detail = desc
    kind = int(kind)
    if kind == 1:                                   # base type
        name = detail[0]
        if name == 'string' or name == 'wstring':
            return ''
        return False if name == 'bool' else _NUMPY_BASE.get(name, float)(0).item()
    if kind == 2:                                   # nested message
        return _convert(None, normalize_type(detail))
    sub, length = detail                            # array (3) or sequence (4)
    if int(sub[0]) == 1 and sub[1][0] in _NUMPY_BASE:
        return np.zeros(length if kind == 3 else 0, dtype=_NUMPY_BASE[sub[1][0]])
    return [_default(sub) for _ in range(length if kind == 3 else 0)]


def _convert(msg: Any, msgtype: str) -> Any:
    """
    Rebuild a message of a foreign typestore as an instance of :data:`TYPESTORE`.

    Fields are copied by name; fields the source lacks (a ROS 1 Range has no
    ``variance``) get zero values, fields the target lacks (a ROS 1 header's
    ``seq``) are dropped.
    """
    cls = TYPESTORE.types[msgtype]
    values = {}
    for name, desc in TYPESTORE.fielddefs[msgtype][1]:
        if msg is None or not hasattr(msg, name):
            values[name] = _default(desc)
            continue
        value = getattr(msg, name)
        if hasattr(value, '__msgtype__'):
            value = _convert(value, normalize_type(value.__msgtype__))
        elif isinstance(value, list) and value and hasattr(value[0], '__msgtype__'):
            value = [_convert(v, normalize_type(v.__msgtype__)) for v in value]
        values[name] = value
    return cls(**values)


# --------------------------------------------------------------------------- fields
# The few fields the mapper needs, straight from the CDR bytes (plain CDR, either
# byte order, as rosbags deserialises them); None for anything unusual, so that
# the caller falls back to the whole message. Kept for its measured gain on the
# whole `dyngrid process`, which without them takes 1.07-1.19x as long: rosbags'
# deserialize_cdr builds every nested message of an Odometry (two covariance
# arrays, the twist) and of a Range for the few numbers read here. On the
# 10-minute corridor (`--rule differential`, compiled kernels, the two run in
# turn, CPU time): 2.16 s with them against 2.44 s without (medians of 10 pairs;
# pair by pair 0.84x; four such series gave 0.84-0.94x); the maps are the same
# bit for bit (docs/drivers.md). Held to rosbags' deserialisation by test_bagio.

_STAMP = {b'\x00\x01': struct.Struct('<iiI'), b'\x00\x00': struct.Struct('>iiI')}
_RANGE_TAIL = {b'\x00\x01': struct.Struct('<ffff'), b'\x00\x00': struct.Struct('>ffff')}
_U32 = {b'\x00\x01': struct.Struct('<I'), b'\x00\x00': struct.Struct('>I')}
_POSE = {b'\x00\x01': struct.Struct('<ddddddd'), b'\x00\x00': struct.Struct('>ddddddd')}


def range_fields(cdr: bytes | memoryview) -> tuple[int, float, float, float, float] | None:
    """
    Read ``(stamp_ns, range, field_of_view, min_range, max_range)`` of a ``sensor_msgs/msg/Range``.

    These are a :class:`~dyngrid_ros.core.reading.Reading` without its sensor
    (``Reading(sensor, *fields)``); the frame id is not read.

    :param cdr: The serialised message (ROS 2 CDR, with its 4-byte encapsulation header).
    :returns: The fields, or None when the bytes are not plain CDR of that layout.
    """
    kind = cdr[:2]
    stamp = _STAMP.get(kind)
    if stamp is None:
        return None
    try:
        sec, nanosec, length = stamp.unpack_from(cdr, 4)
        # frame_id: its characters and NUL end at 16 + length, then radiation_type
        # (1 byte); the float32 fields start at the next multiple of 4 after it.
        start = 16 + length + 1
        start += -(start - 4) % 4
        fov, min_range, max_range, range_ = _RANGE_TAIL[kind].unpack_from(cdr, start)
    except struct.error:
        return None
    if len(cdr) < start + 20:                   # the variance too: the whole message
        return None
    return sec * 1_000_000_000 + nanosec, range_, fov, min_range, max_range


def odometry_fields(cdr: bytes | memoryview
                    ) -> tuple[int, float, float, float, float, float, float] | None:
    """
    Read ``(stamp_ns, x, y, qx, qy, qz, qw)`` of a ``nav_msgs/msg/Odometry`` (its pose).

    :param cdr: The serialised message (ROS 2 CDR, with its 4-byte encapsulation header).
    :returns: The fields, or None when the bytes are not plain CDR of that layout.
    """
    kind = cdr[:2]
    stamp = _STAMP.get(kind)
    if stamp is None:
        return None
    try:
        sec, nanosec, length = stamp.unpack_from(cdr, 4)
        child = 16 + length
        child += -(child - 4) % 4
        (length,) = _U32[kind].unpack_from(cdr, child)
        start = child + 4 + length
        start += -(start - 4) % 8
        x, y, _, qx, qy, qz, qw = _POSE[kind].unpack_from(cdr, start)
    except struct.error:
        return None
    # The rest: 36 + 36 covariances and the twist (6 float64).
    if len(cdr) < start + 8 * (7 + 36 + 6 + 36):
        return None
    return sec * 1_000_000_000 + nanosec, x, y, qx, qy, qz, qw


#: The field readers by message type, for :func:`read_messages` ``fields=``.
FIELDS = {RANGE: range_fields, ODOMETRY: odometry_fields}


class _Decoder:
    """Deserialise one connection's messages into the Jazzy classes where possible."""

    def __init__(self, reader: AnyReader, connection: Any) -> None:
        self.reader = reader
        self.msgtype = normalize_type(connection.msgtype)
        known = self.msgtype in TYPESTORE.fielddefs
        # A ROS 2 bag whose type hash is Jazzy's deserialises directly; anything
        # else goes through the bag's own definitions (and is converted).
        self.direct = (known and reader.is2
                       and connection.digest in ('', None, TYPESTORE.hash_rihs01(self.msgtype)))
        self.convert = known and not self.direct

    def fields(self, reader: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """Return a decoder giving ``reader``'s fields, else (unusual bytes) the message."""
        if not self.direct:
            return self.message
        message = self.message

        def decode(rawdata: Any) -> Any:
            values = reader(rawdata)
            return message(rawdata) if values is None else values
        return decode

    def message(self, rawdata: bytes) -> Any:
        if self.direct:
            return TYPESTORE.deserialize_cdr(rawdata, self.msgtype)
        msg = self.reader.deserialize(rawdata, self.msgtype)
        return _convert(msg, self.msgtype) if self.convert else msg

    def cdr(self, rawdata: bytes) -> bytes:
        if self.reader.is2:
            return bytes(rawdata)
        msg = self.message(rawdata)
        if self.convert:
            return bytes(TYPESTORE.serialize_cdr(msg, self.msgtype))
        return bytes(self.reader.typestore.ros1_to_cdr(rawdata, self.msgtype))


class Bag:
    """
    An open bag: its summary (:meth:`info`) and its messages (:meth:`messages`).

    Opened once for both (opening parses the bag's metadata). Use it as a
    context manager, or :meth:`close` it.

    :raises BagError: for a missing, empty, truncated or corrupt bag (one line).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._reader = _open_reader(self.path)

    def info(self) -> dict[str, Any]:
        """
        Summarise the bag without reading its messages.

        :returns: ``{'path', 'topics': {topic: {'type', 'count'}}, 'message_count',
            'start_ns', 'end_ns', 'start', 'end', 'duration', 'custom_data'}``
            (times in seconds as floats besides the ``_ns`` integers;
            ``custom_data`` the rosbag2 metadata's, empty if none).
        """
        reader = self._reader
        try:
            count = reader.message_count
            ring_order = sorted(reader.topics.items(), key=lambda t: ring_order_key(t[0]))
            topics = {name: {'type': info.msgtype, 'count': info.msgcount}
                      for name, info in ring_order}
            start = reader.start_time if count else 0
            # AnyReader's end time is one past the last message.
            end = max(start, reader.end_time - 1) if count else 0
            custom: dict[str, str] = {}
            for sub in reader.readers:
                metadata = getattr(getattr(sub, 'storage', None), 'metadata', None)
                custom.update(getattr(metadata, 'custom', None) or {})
        except Exception as error:  # noqa: B902 - rosbags raises many kinds on bad files
            raise BagError(f'cannot read bag {self.path}: truncated or corrupt '
                           f'({_one_line(error)})') from None
        return {'path': str(self.path), 'topics': topics, 'message_count': count,
                'start_ns': start, 'end_ns': end, 'start': start * 1e-9, 'end': end * 1e-9,
                'duration': (end - start) * 1e-9, 'custom_data': custom}

    def messages(self, topics: Mapping[str, str] | None = None, *,
                 optional: Mapping[str, str] | None = None, raw: bool = False,
                 fields: Mapping[str, Callable[[Any], Any]] | None = None) -> Iterator[tuple]:
        """
        Give the bag's messages in log-time order (see :func:`read_messages`).

        Types are checked here, before the first message.

        :raises BagError: for an empty bag, a missing topic or a topic of the
            wrong type; while iterating, for a truncated or corrupt bag.
        """
        reader, path = self._reader, self.path
        if reader.message_count == 0:
            raise BagError(f'bag {path} is empty (no messages)')
        connections = _select(reader, path, topics, optional)
        decoders = {id(c): _Decoder(reader, c) for c in connections}
        if raw:
            decode = {key: d.cdr for key, d in decoders.items()}
        else:
            chosen = {normalize_type(k): v for k, v in (fields or {}).items()}
            decode = {key: (d.fields(chosen[d.msgtype]) if d.msgtype in chosen else d.message)
                      for key, d in decoders.items()}
        return _iterate(reader, path, connections, decoders, decode, raw)

    def close(self) -> None:
        """Close the bag (a broken bag closes without an error)."""
        try:
            self._reader.close()
        except Exception:  # noqa: B902 - closing a broken bag must not hide the real error
            pass

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def open_bag(path: str | os.PathLike[str] | Bag) -> Bag:
    """
    Open the bag at ``path`` (a :class:`Bag` as it is).

    :raises BagError: for a missing, empty, truncated or corrupt bag (one line).
    """
    return path if isinstance(path, Bag) else Bag(path)


@contextmanager
def read_messages(path: str | os.PathLike[str] | Bag, topics: Mapping[str, str] | None = None,
                  *, optional: Mapping[str, str] | None = None, raw: bool = False,
                  fields: Mapping[str, Callable[[Any], Any]] | None = None
                  ) -> Iterator[Iterator[tuple]]:
    """
    Open a bag and yield an iterator over its messages in log-time order.

    ``topics`` maps each required topic to its expected type; only those topics
    (and the ``optional`` ones present in the bag, type-checked too) are read.
    With neither, every topic is read. Types are checked before the first
    message. The iterator gives ``(topic, log_time_ns, msg)``, or with
    ``raw=True`` ``(topic, log_time_ns, msgtype, cdr_bytes)`` (ROS 1 bags are
    converted to ROS 2 CDR). ``fields`` maps message types to readers of the
    CDR bytes (such as :data:`FIELDS`): messages of those types that the bag
    stores as Jazzy CDR come as what the reader returns (a tuple), unless it
    returns None; the others as messages. ``path`` may be a :class:`Bag`
    already open (left open).

    :raises BagError: for a missing, empty, truncated or corrupt bag, a missing
        topic or a topic of the wrong type, also while iterating.
    """
    bag = open_bag(path)
    try:
        yield bag.messages(topics, optional=optional, raw=raw, fields=fields)
    finally:
        if bag is not path:
            bag.close()


def _iterate(reader: AnyReader, path: Path, connections: list[Any],
             decoders: dict[int, _Decoder], decode: dict[int, Callable[[Any], Any]],
             raw: bool) -> Iterator[tuple]:
    if not connections:
        return
    try:
        source = reader.messages(connections=connections)
        if raw:
            for connection, log_time, rawdata in source:
                key = id(connection)
                yield connection.topic, log_time, decoders[key].msgtype, decode[key](rawdata)
        else:
            for connection, log_time, rawdata in source:
                yield connection.topic, log_time, decode[id(connection)](rawdata)
    except (GeneratorExit, KeyboardInterrupt, BagError):
        raise
    except Exception as error:  # noqa: B902 - any failure inside the data is corruption
        raise BagError(f'cannot read bag {path}: truncated or corrupt '
                       f'({_one_line(error)})') from None


def bag_info(path: str | os.PathLike[str] | Bag) -> dict[str, Any]:
    """
    Summarise a bag without reading its messages (see :meth:`Bag.info`).

    :raises BagError: as :func:`read_messages`.
    """
    if isinstance(path, Bag):
        return path.info()
    with Bag(path) as bag:
        return bag.info()


# --------------------------------------------------------------------------- writing


class BagWriter:
    """
    Write a rosbag2 directory (MCAP storage, zstd chunk compression) all or nothing.

    ``custom_data`` (strings to strings) goes into the metadata's
    ``custom_data``, as ``ros2 bag record --custom-data`` puts it there.
    Messages go into a temporary sibling directory that is renamed to ``path``
    only when the ``with`` block ends cleanly; an exception (or Ctrl-C) removes
    it and leaves no output. A write the disk refuses (full, read-only, over a
    size limit) is a :class:`BagError` of one line, and leaves no output
    either. An existing ``path`` is refused unless ``overwrite=True``, in
    which case it is replaced only at the end.

    .. code-block:: python

        with BagWriter('out_bag') as bag:
            bag.add_topic('/odom', ODOMETRY)
            bag.write('/odom', stamp_ns, odometry_msg(stamp_ns, 0, 0, 0, 0, 0))
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: bool = True,
                 overwrite: bool = False, custom_data: Mapping[str, str] | None = None
                 ) -> None:
        self.path = Path(path)
        self.compression = compression
        self.overwrite = overwrite
        self.custom_data = dict(custom_data or {})
        self._tmp: Path | None = None
        self._writer: Writer | None = None
        self._connections: dict[str, tuple[Any, str]] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        if self.path.exists() and not self.overwrite:
            raise BagError(f'output {self.path} exists already (refusing to overwrite it)')
        parent = self.path.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise BagError(f'cannot create output directory {parent}: '
                           f'{error.strerror or error}') from None
        # The bag is written as <parent>/.<name>.partial-*/<name> so that its
        # storage file already has its final name (<name>.mcap) inside.
        tmp = parent / f'.{self.path.name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}'
        try:
            tmp.mkdir()
            writer = Writer(tmp / self.path.name, version=9, storage_plugin=StoragePlugin.MCAP)
            if self.compression:
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            for key, value in self.custom_data.items():
                writer.set_custom_data(str(key), str(value))
            writer.open()
        except (OSError, WriterError) as error:
            shutil.rmtree(tmp, ignore_errors=True)
            raise BagError(f'cannot write bag {self.path}: {_one_line(error)}') from None
        self._tmp = tmp
        self._writer = writer
        return self

    def add_topic(self, topic: str, msgtype: str, qos: Qos | str | Sequence[Qos] | None = None
                  ) -> None:
        """
        Add a topic of a type of :data:`TYPESTORE`.

        ``qos`` is a rosbags ``Qos``, a list of them, ``'sensor'`` or ``'map'``;
        by default :data:`MAP_QOS` for occupancy grids and :data:`SENSOR_QOS`
        otherwise.
        """
        writer = self._open_writer()
        topic = normalize_topic(topic)
        msgtype = normalize_type(msgtype)
        if topic in self._connections:
            raise BagError(f'topic {topic} added twice to {self.path}')
        if msgtype not in TYPESTORE.fielddefs:
            raise BagError(f'unknown message type {msgtype} for topic {topic}')
        if qos is None:
            profiles = [MAP_QOS if msgtype == OCCUPANCY_GRID else SENSOR_QOS]
        elif isinstance(qos, str):
            if qos not in _QOS_BY_NAME:
                raise BagError(f'unknown QoS profile {qos!r} for topic {topic} '
                               f'(choose from {", ".join(sorted(_QOS_BY_NAME))})')
            profiles = [_QOS_BY_NAME[qos]]
        elif isinstance(qos, Qos):
            profiles = [qos]
        else:
            profiles = list(qos)
        connection = writer.add_connection(topic, msgtype, typestore=TYPESTORE,
                                           serialization_format='cdr',
                                           offered_qos_profiles=profiles)
        self._connections[topic] = (connection, msgtype)
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Serialise ``msg`` (a :data:`TYPESTORE` message), write it at log time ``stamp_ns``."""
        connection, msgtype = self._connection(topic)
        self._write(connection, stamp_ns, TYPESTORE.serialize_cdr(msg, msgtype))

    def write_raw(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write already serialised CDR bytes at log time ``stamp_ns``."""
        connection, _ = self._connection(topic)
        self._write(connection, stamp_ns, data)

    def _write(self, connection: Any, stamp_ns: int, data: bytes | memoryview) -> None:
        try:
            self._writer.write(connection, int(stamp_ns), data)
        except (OSError, WriterError) as error:     # a full disk, a file size limit
            raise self._failed(error) from None
        self.counts[connection.topic] += 1

    def _failed(self, error: BaseException) -> BagError:
        """Give the one-line error of a write that failed (an OSError: its text, no errno)."""
        text = getattr(error, 'strerror', None) or _one_line(error)
        return BagError(f'cannot write bag {self.path}: {text}')

    def _open_writer(self) -> Writer:
        if self._writer is None:
            raise BagError(f'bag writer for {self.path} is not open (use it in a with block)')
        return self._writer

    def _connection(self, topic: str) -> tuple[Any, str]:
        self._open_writer()
        try:
            return self._connections[normalize_topic(topic)]
        except KeyError:
            raise BagError(f'topic {normalize_topic(topic)} was not added to {self.path}'
                           ) from None

    def __exit__(self, exc_type: Any, exc: Any, traceback: Any) -> None:
        writer, self._writer = self._writer, None
        tmp, self._tmp = self._tmp, None
        if writer is None or tmp is None:
            return
        if exc_type is None:
            try:
                writer.close()
                self._commit(tmp)
                return
            except (OSError, WriterError) as error:
                shutil.rmtree(tmp, ignore_errors=True)
                raise self._failed(error) from None
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        try:
            writer.abort()
        except Exception:  # noqa: B902 - the original exception is the one to report
            pass
        shutil.rmtree(tmp, ignore_errors=True)

    def _commit(self, tmp: Path) -> None:
        if self.path.exists() or self.path.is_symlink():
            if not self.overwrite:
                raise BagError(f'output {self.path} appeared while writing (not overwriting)')
            old = tmp / 'old'
            os.replace(self.path, old)
        os.replace(tmp / self.path.name, self.path)
        shutil.rmtree(tmp, ignore_errors=True)


def grid_data_array(msg: Any) -> np.ndarray:
    """Return an OccupancyGrid's data as an int8 numpy array of shape (height, width)."""
    data = np.asarray(msg.data, dtype=np.int8)
    return data.reshape(int(msg.info.height), int(msg.info.width))
