"""Simulated bags rewritten as real drivers and robots deliver them: clocks, namespaces, frames."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable

from dyngrid_ros.data_io.bagio import bag_info, BagWriter, normalize_type, read_messages

#: (topic, log time ns, message) -> the messages to write instead (none: dropped).
Change = Callable[[str, int, Any], Iterable[tuple[str, int, Any]]]


def rewrite_bag(source: Path, out: Path, change: Change,
                types: dict[str, str] | None = None) -> Path:
    """
    Write every message of ``source`` through ``change`` into the MCAP bag ``out``.

    ``types`` gives the type of a topic that ``change`` makes up (the others
    keep the source's).
    """
    known = {t: normalize_type(v['type']) for t, v in bag_info(source)['topics'].items()}
    known.update(types or {})
    with read_messages(source) as messages, BagWriter(out) as writer:
        added: set[str] = set()
        for topic, log_ns, msg in messages:
            for new_topic, new_ns, new_msg in change(topic, log_ns, msg):
                if new_topic not in added:
                    writer.add_topic(new_topic, known.get(new_topic, known.get(topic)))
                    added.add(new_topic)
                writer.write(new_topic, new_ns, new_msg)
    return out


def shift_header(msg: Any, offset_ns: int) -> Any:
    """Move a message's header stamp by ``offset_ns`` (in place; the message is returned)."""
    stamp = msg.header.stamp
    total = stamp.sec * 1_000_000_000 + stamp.nanosec + offset_ns
    stamp.sec, stamp.nanosec = divmod(total, 1_000_000_000)
    return msg


def local_maps(bag: Path) -> list[bytes]:
    """Give the data of every ``/local_map`` of a ``dyngrid process`` output, in order."""
    with read_messages(bag) as messages:
        return [bytes(memoryview(msg.data).cast('B')) for _, _, msg in messages]


def merge_bags(sources: Iterable[tuple[Path, Change]], out: Path) -> Path:
    """Write the messages of several bags, each through its own change, into one, in time order."""
    items: list[tuple[int, int, int, str, Any]] = []
    types: dict[str, str] = {}
    for n, (source, change) in enumerate(sources):
        known = {t: normalize_type(v['type']) for t, v in bag_info(source)['topics'].items()}
        with read_messages(source) as messages:
            for k, (topic, log_ns, msg) in enumerate(messages):
                for new_topic, new_ns, new_msg in change(topic, log_ns, msg):
                    types.setdefault(new_topic, known[topic])
                    items.append((new_ns, n, k, new_topic, new_msg))
    items.sort(key=lambda item: item[:3])
    with BagWriter(out) as writer:
        for topic, kind in types.items():
            writer.add_topic(topic, kind)
        for log_ns, _, _, topic, msg in items:
            writer.write(topic, log_ns, msg)
    return out
