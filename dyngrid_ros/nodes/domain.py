"""
The DDS domain a command joins: ``ROS_DOMAIN_ID``, checked before rclpy opens DDS.

Fast DDS derives its UDP ports from the domain id (7400 + 250 x id + ...), so
an id above 232 gives ports past 65535 and it fails deep inside, printing a
port error; rcl takes a negative value as the default domain without a word,
and names a value that is not a number only by its C source line. Every
command that opens DDS (the nodes, ``dyngrid play``, ``dyngrid demo``,
``dyngrid bench --live``) calls :func:`check_domain_id` first, so a bad value
is refused in one line naming it.

No ROS import: the check runs before rclpy is loaded.
"""

from __future__ import annotations

import os
import re
from typing import Mapping

from dyngrid_ros.core.params import ParamError

__all__ = ['DomainIdError', 'MAX_DOMAIN_ID', 'check_domain_id', 'domain_id']

#: The largest domain id whose ports fit (ROS 2's "Domain ID" concept page: 0-232).
MAX_DOMAIN_ID = 232

_DIGITS = re.compile(r'[0-9]+')


class DomainIdError(ParamError):
    """A DDS domain id outside 0-232, or not a number; one line naming it."""


def domain_id(value: str | int, name: str = 'ROS_DOMAIN_ID') -> int:
    """
    Return ``value`` as a domain id.

    :param name: What the value was given as (``ROS_DOMAIN_ID``, ``--domain-id``).
    :raises DomainIdError: for a value that is not an integer in 0-232.
    """
    given = str(value)
    text = given.strip()
    if _DIGITS.fullmatch(text) and int(text) <= MAX_DOMAIN_ID:
        return int(text)
    shown = given if text == given and text else repr(given)
    raise DomainIdError(f'{name}={shown} is not allowed: expected an integer from 0 to '
                        f'{MAX_DOMAIN_ID} (DDS derives its ports from it)')


def check_domain_id(environ: Mapping[str, str] | None = None) -> int | None:
    """
    Check the environment's ``ROS_DOMAIN_ID`` (``os.environ`` when None).

    :returns: The domain id, or None when it is unset or empty (rmw's default
        domain, 0).
    :raises DomainIdError: for a value that is not an integer in 0-232.
    """
    value = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '')
    if value.strip() == '':
        return None
    return domain_id(value)
