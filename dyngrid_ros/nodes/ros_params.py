"""
Node parameters from :class:`~dyngrid_ros.core.params.ParamSpec` declarations (rclpy).

What the ``mapper`` and ``avoider`` nodes share: the ``ParameterDescriptor``
of a parameter with its description and range, the one-line refusal of a bad
value at start-up, the parameter list of ``--help``, and the check of a
``--params-file`` argument before rcl sees it. Imports rclpy and message
packages only.
"""

from __future__ import annotations

import array
import math
import re
import sys
import time
import typing
from typing import Any, Callable, Collection, Mapping, Sequence

from builtin_interfaces.msg import Time
from dyngrid_ros.core.params import guess_words, ParamError, ParamSpec, RCLPY_PARAMETERS
from dyngrid_ros.nodes.domain import check_domain_id, DomainIdError
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
import yaml

__all__ = ['RCLPY_PARAMETERS', 'StartupError', 'TYPE_WORDS', 'as_declared', 'declare_parameters',
           'describe', 'integers_as_doubles',
           'empty_lists', 'init_problem', 'missing_params_file', 'params_files_not_applied',
           'parameter_lines', 'plain', 'refusal', 'ros_type', 'ros_value', 'run_node',
           'stamp_seconds', 'WarningThrottle', 'with_guesses']


class StartupError(Exception):
    """A parameter given at start-up that the node cannot run with (one line)."""


def stamp_seconds(stamp: Time) -> float:
    """Give a ``builtin_interfaces/Time`` in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def ros_type(kind: Any, default: Any) -> int:
    """Return the rcl parameter type of a parameter of type ``kind``."""
    scalar = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
              float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
    if kind in scalar:
        return scalar[kind]
    item = next(iter(typing.get_args(kind)), None)
    if item is None and isinstance(default, (list, tuple)) and default:
        item = type(default[0])
    arrays = {bool: ParameterType.PARAMETER_BOOL_ARRAY,
              int: ParameterType.PARAMETER_INTEGER_ARRAY,
              float: ParameterType.PARAMETER_DOUBLE_ARRAY,
              str: ParameterType.PARAMETER_STRING_ARRAY}
    if item in arrays:
        return arrays[item]
    raise TypeError(f'cannot declare a parameter of type {kind!r}')


TYPE_WORDS = {
    ParameterType.PARAMETER_BOOL: 'true or false',
    ParameterType.PARAMETER_INTEGER: 'an integer',
    ParameterType.PARAMETER_DOUBLE: 'a number',
    ParameterType.PARAMETER_STRING: 'a string',
    ParameterType.PARAMETER_BOOL_ARRAY: 'a list of booleans',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'a list of integers',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'a list of numbers (e.g. [0.1, -0.2])',
    ParameterType.PARAMETER_STRING_ARRAY: 'a list of strings',
}


def ros_value(kind: int, default: Any) -> Any:
    """Convert a default to the Python value rclpy infers the rcl type ``kind`` from."""
    if kind == ParameterType.PARAMETER_DOUBLE:
        return float(default)
    if kind == ParameterType.PARAMETER_INTEGER:
        return int(default)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in default]
    if kind == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(v) for v in default]
    if kind in (ParameterType.PARAMETER_STRING_ARRAY, ParameterType.PARAMETER_BOOL_ARRAY):
        return list(default)
    return default


def plain(value: Any) -> Any:
    """Give a parameter value as plain Python (arrays as lists)."""
    if isinstance(value, (array.array, tuple, list)):
        return list(value)
    return value


def describe(name: str, kind: Any, default: Any, spec: ParamSpec | None) -> ParameterDescriptor:
    """
    Build the descriptor of one node parameter from its :class:`ParamSpec`.

    Closed numeric ranges become ``FloatingPointRange``/``IntegerRange`` (rclpy
    enforces them); open ends and constraints between parameters are checked
    by the node's set-parameters callback, and are spelled out in
    ``additional_constraints``.
    """
    kind_id = ros_type(kind, default)
    descriptor = ParameterDescriptor(name=name, type=kind_id)
    if spec is None:
        return descriptor
    descriptor.description = spec.description
    scalar = kind if kind in (bool, int, float, str) else None
    if scalar is not None:
        descriptor.additional_constraints = spec.allowed(scalar)
    if spec.low is not None and spec.high is not None:
        if kind_id == ParameterType.PARAMETER_DOUBLE:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                   step=0.0)]
        elif kind_id == ParameterType.PARAMETER_INTEGER:
            descriptor.integer_range = [
                IntegerRange(from_value=int(math.ceil(spec.low)),
                             to_value=int(math.floor(spec.high)), step=1)]
    return descriptor


def refusal(name: str, value: Any, kind: Any, spec: ParamSpec | None,
            descriptor: ParameterDescriptor, error: Exception) -> str:
    """Say in one line why rclpy refused ``value`` for ``name`` at its declaration."""
    if isinstance(error, InvalidParameterTypeException):
        return (f'{name}={value!r} has the wrong type: expected '
                f'{TYPE_WORDS.get(descriptor.type, "another type")}')
    if spec is not None and kind in (bool, int, float, str):
        try:
            spec.check(name, value, kind)
        except ParamError as refused:
            return str(refused)
    return f'{name}={value!r} is not allowed: {error}'


def integers_as_doubles(node: Any) -> Callable[[list[Parameter]], list[Parameter]]:
    """
    Give a pre-set callback that takes an integer where ``node`` declares a double.

    For changes at run time (``ros2 param set /dyngrid_mapper resolution 1``),
    as :func:`declare_parameters` takes them at start-up: rclpy would refuse
    the integer as the wrong type before the node's checks see it.
    """
    def widen(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            if node.has_parameter(p.name):
                value = as_declared(plain(p.value), node.describe_parameter(p.name).type)
                if value is not None:
                    p = Parameter(p.name, value=value)
            out.append(p)
        return out
    return widen


def declare_parameters(node: Any, declared: Mapping[str, tuple[Any, Any, ParamSpec]], *,
                       read_only: Collection[str] = ()) -> list[str]:
    """
    Declare a node's parameters ``name -> (kind, default, spec)`` with their descriptors.

    The node is built with ``automatically_declare_parameters_from_overrides``,
    so that what was given (``-p``, ``--params-file``) is there to read: each
    of ``declared`` is declared again with its descriptor (rclpy takes the
    given value and checks its type and range), the rest is undeclared. An
    array whose default is empty is declared by its type alone, unset until
    given (rclpy would take ``[]`` for a byte array): reading it unset raises
    rclpy's ``ParameterUninitializedException``. The names in ``read_only`` take
    their value at start-up only.

    :returns: The names given that are none of ``declared`` nor rclpy's own
        (``qos_overrides.*`` left out), to warn about.
    :raises StartupError: for a given value that rclpy refuses, naming it.
    """
    given = node.get_parameters_by_prefix('')
    for name, (kind, default, spec) in declared.items():
        descriptor = describe(name, kind, default, spec)
        descriptor.read_only = name in read_only
        if name in given:
            node.undeclare_parameter(name)
        initial = ros_value(descriptor.type, default)
        if isinstance(initial, list) and not initial:
            initial = Parameter.Type(descriptor.type)
        widened = as_declared(plain(given[name].value), descriptor.type) if name in given \
            else None
        if widened is not None:
            initial = widened
        try:
            node.declare_parameter(name, initial, descriptor,
                                   ignore_override=widened is not None)
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            value = given[name].value if name in given else default
            raise StartupError(
                refusal(name, plain(value), kind, spec, descriptor, error)) from None
    unknown = sorted(n for n in given if n not in declared and n not in RCLPY_PARAMETERS)
    for name in unknown:
        node.undeclare_parameter(name)
    return [n for n in unknown if not n.startswith('qos_overrides.')]


def with_guesses(unknown: Sequence[str], known: Sequence[str]) -> list[str]:
    """Give each unknown name with the known ones it is close to, if any (a typo)."""
    return [guess_words(name, known) for name in unknown]


def as_declared(value: Any, kind: int) -> Any:
    """
    Give a value given at start-up as the declared type takes it, or None if it is not one.

    An integer is a double where a double is declared (``-p resolution:=1``,
    ``sensor_x:=[1, 0]``, as ROS users write them and as the tools take them);
    rclpy would refuse it as the wrong type.
    """
    if kind == ParameterType.PARAMETER_DOUBLE and isinstance(value, int) \
            and not isinstance(value, bool):
        return float(value)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY and not isinstance(value, (str, bytes)) \
            and hasattr(value, '__len__') and len(value) \
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    return None


def parameter_lines(declared: Mapping[str, tuple[Any, Any, ParamSpec]]) -> list[str]:
    """List parameters for ``--help``: ``  name = default: description (allowed values)``."""
    lines = []
    for name, (kind, default, spec) in declared.items():
        if isinstance(default, (list, tuple)):
            shown = f'[{len(default)} values]' if default else '[]'
            lines.append(f'  {name} = {shown}: {spec.description}')
            continue
        shown = repr(default)
        if isinstance(default, float):
            # As a double is written on the command line: 10.0, not 10.
            shown = f'{default:.6g}'
            shown += '' if any(c in shown for c in '.en') else '.0'
        lines.append(f'  {name} = {shown}: {spec.description} ({spec.allowed(kind)})')
    return lines


def missing_params_file(args: Sequence[str]) -> str | None:
    """
    Name a ``--params-file`` argument that cannot be read or is not YAML.

    rcl would log a cryptic error, and then an error line of its own.
    """
    for flag, path in zip(args, args[1:]):
        if flag == '--params-file':
            try:
                with open(path, 'rb') as f:
                    yaml.safe_load(f)
            except OSError as error:
                return f'--params-file {path}: {error.strerror}'
            except yaml.YAMLError as error:
                mark = getattr(error, 'problem_mark', None)
                where = f' at line {mark.line + 1}' if mark is not None else ''
                problem = getattr(error, 'problem', None) or 'a syntax error'
                return f'--params-file {path} is not valid YAML{where}: {problem}'
    return None


def _empty_in(section: Any, prefix: str = '') -> list[str]:
    if not isinstance(section, dict):
        return []
    names = []
    for key, value in section.items():
        if isinstance(value, dict):
            names += _empty_in(value, f'{prefix}{key}.')
        elif value == []:
            names.append(f'{prefix}{key}')
    return names


def empty_lists(args: Sequence[str]) -> list[str]:
    """
    Name the parameters given as ``[]`` (``-p NAME:=[]`` or in a ``--params-file``).

    rcl gives an empty list no type, and rclpy cannot declare it: the node
    would stop with a traceback that names no parameter.
    """
    names = []
    for flag, value in zip(args, args[1:]):
        if flag in ('-p', '--param'):
            name, sep, text = value.partition(':=')
            if sep and text.strip() == '[]':
                names.append(name)
        elif flag == '--params-file':
            try:
                with open(value, encoding='utf-8') as f:
                    nodes = yaml.safe_load(f)
            except (OSError, yaml.YAMLError):
                continue
            for section in (nodes.values() if isinstance(nodes, dict) else ()):
                if isinstance(section, dict):
                    names += _empty_in(section.get('ros__parameters'))
    return names


def _section_matches(key: str, node: str) -> bool:
    """Say whether a params file's section ``key`` applies to the node ``node`` (as rcl)."""
    tokens = (key if key.startswith('/') else '/' + key).split('/')[1:]
    pattern = ''.join('(?:/[^/]+)*' if t == '**' else '/[^/]+' if t == '*'
                      else '/' + re.escape(t) for t in tokens)
    return re.fullmatch(pattern, node) is not None


def params_files_not_applied(args: Sequence[str], node: str) -> list[str]:
    """
    Name each ``--params-file`` that has no section for the node ``node`` (its full name).

    rcl ignores such a file without a word: a node started with a file for
    another node name (``mapper:`` for ``dyngrid_mapper``) runs on its defaults.
    """
    problems = []
    for flag, path in zip(args, args[1:]):
        if flag != '--params-file':
            continue
        try:
            with open(path, encoding='utf-8') as f:
                nodes = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue                # rcl has read it: it would have said otherwise
        keys = [str(k) for k in nodes] if isinstance(nodes, dict) else []
        if not any(_section_matches(k, node) for k in keys):
            problems.append(f'--params-file {path} has no section for {node} (its sections: '
                            f'{", ".join(keys) or "none"}): none of its parameters apply')
    return problems


def init_problem(error: Exception) -> str:
    """Say in one line why rcl refused the arguments, without its source locations."""
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    if type(error).__name__ == 'UnknownROSArgsError':
        # rclpy says only "['--help']".
        return (f'unknown ROS argument(s) after --ros-args: {text.strip("[]")} '
                '(-h and --help go before --ros-args)')
    return re.sub(r',? at /\S+:\d+', '', text)


def run_node(name: str, make_node: Callable[[], Any], usage: Callable[[], str],
             args: Sequence[str] | None = None) -> int:
    """
    Run a node as its ``main()``: ``--help``, and a bad start one line on stderr and status 2.

    Checks the ``--params-file`` argument and ``ROS_DOMAIN_ID`` before rcl
    sees them, builds the node with ``make_node`` (a :class:`StartupError` or
    rclpy's ``ParameterException`` is a bad start) and spins it until
    Ctrl-C or shutdown.
    """
    argv = list(sys.argv[1:] if args is None else args)
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in own or '--help' in own:
        print(usage())
        return 0
    if own:
        # Without --ros-args, rcl would ignore them and the node run on its defaults.
        print(f'{name}: error: unrecognized argument(s) {" ".join(own)}: ROS arguments '
              '(-p NAME:=VALUE, --params-file FILE, -r FROM:=TO) go after --ros-args',
              file=sys.stderr)
        return 2
    problem = missing_params_file(argv)
    if problem is None:
        try:
            check_domain_id()
        except DomainIdError as error:
            problem = str(error)
    if problem is not None:
        print(f'{name}: error: {problem}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args)
    except Exception as error:  # noqa: B902 - rcl reports bad arguments as RCLError
        print(f'{name}: error: {init_problem(error)}', file=sys.stderr)
        return 2
    try:
        node = make_node()
    except (StartupError, ParameterException) as error:
        print(f'{name}: error: {str(error).splitlines()[0]}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except ValueError as error:
        # rclpy declaring what was given: an empty list has no type.
        empty = empty_lists(argv)
        if 'PARAMETER_NOT_SET' not in str(error) or not empty:
            raise
        print(f'{name}: error: {empty[0]}=[] cannot be given at start-up (ROS cannot tell '
              f'the type of an empty list): leave {empty[0]} out for its default',
              file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    for problem in params_files_not_applied(argv, node.get_fully_qualified_name()):
        node.get_logger().warning(problem)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class WarningThrottle:
    """
    Log a warning of each kind at most once every ``period`` seconds.

    The warnings held back are counted and said with the next one of their kind.
    """

    def __init__(self, period: float) -> None:
        self.period = period
        self._last: dict[str, tuple[float, int]] = {}

    def __call__(self, logger: Any, key: str, text: str) -> None:
        """Warn ``text`` through ``logger`` unless ``key`` was warned about lately."""
        now = time.monotonic()
        last, suppressed = self._last.get(key, (-math.inf, 0))
        if now - last < self.period:
            self._last[key] = (last, suppressed + 1)
            return
        more = f' [{suppressed} more like it since the last warning]' if suppressed else ''
        logger.warning(text + more)
        self._last[key] = (now, 0)
