"""
Argument types the ``dyngrid`` tools share: a bad value is one line naming it.

Each is an ``argparse`` ``type=``: it parses the text or raises
``argparse.ArgumentTypeError`` with the reason.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable, Sequence

from dyngrid_ros.core.params import close_name, ParamError
from dyngrid_ros.core.ring import ring_order_problem

__all__ = ['add_any_order_argument', 'check_ring_order', 'positive_up_to', 'rule_names', 'seed',
           'split_names']


def seed(text: str) -> int:
    """Parse a random seed: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'{text} is negative (seeds are integers >= 0)')
    return value


def positive_up_to(high: float, unit: str = '') -> Callable[[str], float]:
    """Give a parser of a finite number in (0, ``high``] (``unit`` names it in the error)."""
    words = f' {unit}' if unit else ''

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
        if not (math.isfinite(value) and 0 < value <= high):
            raise argparse.ArgumentTypeError(f'{text} is out of range (0, {high:g}]{words}')
        return value

    return parse


def split_names(values: Sequence[str]) -> list[str]:
    """Split names given with commas, spaces or both (``['a,b', 'c']``) into one list."""
    return [n.strip() for v in values for n in v.split(',') if n.strip()]


def rule_names(values: Sequence[str], known: Sequence[str], option: str = '--rules') -> list[str]:
    """
    Read a list of rule names given either way: ``a,b``, ``a b`` or both; ``all`` for ``known``.

    :raises ParamError: naming the unknown names and the known ones.
    """
    names = split_names(values)
    if names == ['all']:
        return list(known)
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        given = ' '.join(values)
        close = close_name(unknown[0], list(known)) if unknown else None
        guess = f' (did you mean {close}?)' if close else ''
        raise ParamError(f'{option} {given!r} is not allowed{guess}: expected all or rule '
                         f'names separated by commas or spaces, of {", ".join(known)}')
    return names


def add_any_order_argument(parser: Any) -> None:
    """Add ``--any-order``: take ``--sonar-topics`` in the order given, even out of ring order."""
    parser.add_argument('--any-order', action='store_true',
                        help='take --sonar-topics in the order given even when their indices '
                             'are out of ring order (sonar_0, sonar_10, sonar_2, ...; refused '
                             'without it: the i-th topic is the i-th transducer)')


def check_ring_order(topics: Sequence[str] | None, any_order: bool,
                     option: str = '--sonar-topics') -> None:
    """
    Refuse a list of sonar topics whose indices are out of ring order, unless ``any_order``.

    :raises ParamError: naming the first topic out of place and the order expected.
    """
    if not topics or any_order:
        return
    problem = ring_order_problem(list(topics))
    if problem is not None:
        raise ParamError(f'{option}: {problem} (--any-order takes them as given)')
