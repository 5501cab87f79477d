"""
Typed, range-checked parameter sets shared by the rules and the sonar model.

A parameter set is a frozen dataclass whose fields are declared with
:func:`param`. Each field carries its description and its allowed range, so
that the same declaration validates values in the library, documents the CLI
and declares the ROS parameters of the node.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import difflib
import math
from typing import Any, ClassVar, Mapping, Sequence

__all__ = ['ParamError', 'ParamSet', 'ParamSpec', 'RCLPY_PARAMETERS', 'close_name', 'close_names',
           'guess_words', 'param', 'unknown_names']

#: Parameters rclpy declares on every node (``ros2 param dump`` writes them too).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def close_names(name: str, known: Sequence[str]) -> list[str]:
    """
    Give the known names that ``name`` is close to: the same last part, else a typo.

    ``memory`` is ``majority.memory`` without its prefix (difflib alone would
    not say so: the names differ by more than half); ``decay`` is the decay of
    four rules, and all four are given.
    """
    leaf = name.rpartition('.')[2]
    same = [k for k in known if k != name and k.rpartition('.')[2] == leaf]
    return same or difflib.get_close_matches(name, known, n=1)


def close_name(name: str, known: Sequence[str]) -> str | None:
    """Give the known name that ``name`` is closest to (a typo), or None."""
    close = close_names(name, known)
    return close[0] if close else None


def guess_words(name: str, known: Sequence[str]) -> str:
    """Say ``name`` with the known names it is close to (``memory (did you mean ...?)``)."""
    close = close_names(name, known)
    if not close:
        return name
    said = close[0] if len(close) == 1 else ', '.join(close[:-1]) + ' or ' + close[-1]
    return f'{name} (did you mean {said}?)'


def unknown_names(unknown: Sequence[str], known: Sequence[str], listed_in: str) -> ParamError:
    """
    Refuse names that are not known, each with its guess: the node's and the tools' words.

    An unknown name is refused, not ignored: a misspelt one would leave its
    parameter at the default without a word.
    """
    names = ', '.join(guess_words(n, known) for n in unknown)
    plural = 's' if len(unknown) > 1 else ''
    return ParamError(f'unknown parameter{plural} {names}: refused, as a misspelt name would '
                      f'leave its parameter at the default; {listed_in} list the known names')


class ParamError(ValueError):
    """A parameter value outside its allowed range or of the wrong type."""


@dataclass(frozen=True)
class ParamSpec:
    """
    The contract of one parameter.

    :ivar description: One line for ``--help`` and the ROS parameter descriptor.
    :ivar low: Lower bound, or None.
    :ivar high: Upper bound, or None.
    :ivar low_open: True if ``low`` itself is not allowed.
    :ivar high_open: True if ``high`` itself is not allowed.
    :ivar choices: Allowed values of a string parameter.

    """

    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()

    def allowed(self, kind: type) -> str:
        """Say in words what values are allowed."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        what = {int: 'an integer', bool: 'true or false', str: 'a string'}.get(kind, 'a number')
        if self.low is None and self.high is None:
            return what
        lo = '-inf' if self.low is None else _fmt(self.low)
        hi = 'inf' if self.high is None else _fmt(self.high)
        left = '(' if self.low_open or self.low is None else '['
        right = ')' if self.high_open or self.high is None else ']'
        return f'{what} in {left}{lo}, {hi}{right}'

    def check(self, name: str, value: Any, kind: type) -> Any:
        """Return ``value`` converted to ``kind``, or raise :class:`ParamError`."""
        value = _coerce(name, value, kind, self)
        if self.choices and value not in self.choices:
            raise ParamError(f'{name}={value!r} is not allowed: expected {self.allowed(kind)}')
        if kind in (int, float):
            bad = math.isnan(value) or (
                self.low is not None
                and (value < self.low or (self.low_open and value == self.low))) or (
                self.high is not None
                and (value > self.high or (self.high_open and value == self.high)))
            if bad:
                raise ParamError(
                    f'{name}={_fmt(value)} is out of range: expected {self.allowed(kind)}')
        return value


def _fmt(value: float) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _coerce(name: str, value: Any, kind: type, spec: ParamSpec) -> Any:
    """Convert strings from the command line and ints given for floats."""
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false', '1', '0', 'yes', 'no'):
            return value.lower() in ('true', '1', 'yes')
    elif kind is int:
        if isinstance(value, bool):
            pass
        elif isinstance(value, int):
            return value
        elif isinstance(value, float) and value.is_integer():
            return int(value)
        elif isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
    elif kind is str:
        if isinstance(value, str):
            return value
    raise ParamError(f'{name}={value!r} is not allowed: expected {spec.allowed(kind)}')


def param(default: Any, description: str, *, low: float | None = None,
          high: float | None = None, low_open: bool = False, high_open: bool = False,
          choices: Sequence[str] = ()) -> Any:
    """Declare a field of a :class:`ParamSet` with its description and range."""
    spec = ParamSpec(description, low, high, low_open, high_open, tuple(choices))
    return field(default=default, metadata={'spec': spec})


@dataclass(frozen=True)
class ParamSet:
    """
    Base of the frozen parameter dataclasses.

    Subclasses declare fields with :func:`param` and may override
    :meth:`_check_together` for constraints between fields. Values are
    validated (and converted, e.g. ``'12'`` to ``12``) on construction, so an
    instance is always valid.
    """

    prefix: ClassVar[str] = ''

    def __post_init__(self) -> None:
        for f in fields(self):
            kind = _kind(f.type)
            value = f.metadata['spec'].check(self.qualified(f.name), getattr(self, f.name), kind)
            object.__setattr__(self, f.name, value)
        self._check_together()

    def _check_together(self) -> None:
        """Raise :class:`ParamError` when fields are inconsistent together."""

    def _refuse(self, message: str) -> None:
        raise ParamError(message)

    @classmethod
    def qualified(cls, name: str) -> str:
        """Name a field as the node declares it (``majority.memory``)."""
        return f'{cls.prefix}.{name}' if cls.prefix else name

    @classmethod
    def specs(cls) -> dict[str, tuple[type, Any, ParamSpec]]:
        """Map field name to (type, default, spec), in declaration order."""
        return {f.name: (_kind(f.type), f.default, f.metadata['spec']) for f in fields(cls)}

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ParamSet:
        """Build from a mapping; unknown names are refused with the known ones."""
        known = cls.specs()
        for name in values:
            if name not in known:
                raise ParamError(
                    f'unknown parameter {cls.qualified(name)!r}: known are '
                    + ', '.join(cls.qualified(n) for n in known))
        return cls(**values)

    def with_values(self, **values: Any) -> ParamSet:
        """Return a copy with some values changed (validated)."""
        return replace(self, **values)

    def as_dict(self) -> dict[str, Any]:
        """All values by field name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _kind(annotation: Any) -> type:
    names = {'int': int, 'float': float, 'str': str, 'bool': bool}
    if isinstance(annotation, str):
        return names[annotation]
    return annotation
