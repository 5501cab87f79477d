"""
Several robots in one log: their namespaces, and one robot's topics.

A log recorded from several robots holds each one's topics under its
namespace (``/PIONIER1/RosAria/sonar``, ``/PIONIER4/RosAria/sonar``, ...). The
tools map one robot at a time (``--namespace NS``): the sonar topics, the
odometry, the RosAria cloud and RosAria's pose are then looked up under
``NS``. :func:`robot_namespaces` finds the namespaces of a bag from the
topics a robot's input has (by type and by the relative name the tools look
for), so that a bag of several robots given without a namespace is refused
with the list of them rather than read as one robot with no topics.
"""

from __future__ import annotations

from typing import Iterable, Mapping

from dyngrid_ros.data_io.bagbase import BagError, normalize_topic, ODOMETRY, RANGE
from dyngrid_ros.data_io.rosaria import CLOUD_TYPES

__all__ = ['in_namespace', 'robot_namespaces', 'RobotsError', 'check_one_robot']

#: The types of a robot's own input topics.
_INPUT_TYPES = frozenset((RANGE, ODOMETRY, *CLOUD_TYPES, 'p2os_msgs/msg/SonarArray'))


class RobotsError(BagError):
    """A bag holds several robots and no namespace says which one to map."""


def in_namespace(topic: str, namespace: str) -> str:
    """
    Give ``topic`` under ``namespace``: ``odom`` and ``/odom`` become ``/NS/odom``.

    With no namespace (empty or ``/``) the topic is given as it is (with a
    leading ``/``); one already under the namespace stays as it is.
    """
    ns = '/' + namespace.strip('/')
    topic = normalize_topic(topic)
    if ns == '/' or topic == ns or topic.startswith(ns + '/'):
        return topic
    return ns + topic


def robot_namespaces(topic_types: Mapping[str, str], names: Iterable[str]) -> list[str]:
    """
    Give the namespaces under which the bag has a robot's input topics.

    :param topic_types: Topic -> type (full names) of the bag.
    :param names: The topics a robot's input may have, relative to its
        namespace (``sonar_0``, ``odom``, ``RosAria/sonar``, ...).
    :returns: The namespaces (``/PIONIER1``, ...), sorted; not the root.
    """
    suffixes = {'/' + n.strip('/') for n in names}
    found = set()
    for topic, kind in topic_types.items():
        if kind not in _INPUT_TYPES:
            continue
        topic = normalize_topic(topic)
        for suffix in suffixes:
            if topic.endswith(suffix) and len(topic) > len(suffix):
                found.add(topic[:-len(suffix)])
    return sorted(found)


def check_one_robot(path: str, topic_types: Mapping[str, str], names: Iterable[str],
                    namespace: str) -> None:
    """
    Refuse a bag with several robots when no ``namespace`` picks one.

    :raises RobotsError: one line naming the namespaces found and ``--namespace``.
    """
    if namespace.strip('/'):
        return
    found = robot_namespaces(topic_types, names)
    if len(found) >= 2:
        raise RobotsError(f'bag {path} holds {len(found)} robots (namespaces '
                          f'{", ".join(found)}): choose one with --namespace, e.g. '
                          f'--namespace {found[0]}')
