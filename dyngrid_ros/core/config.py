"""
The mapper's configuration: every node parameter, validated in one place (SPEC §8).

:class:`MapperConfig` is what the pipeline needs. It is built from the node's
flat parameter names (``rule``, ``resolution``, ``majority.memory``,
``sonar.arc_width``, ``sensor_x``, ...) with :meth:`MapperConfig.from_parameters`
and turned back into them with :meth:`MapperConfig.to_parameters`.
:data:`NODE_PARAMETERS` gives every name's type, default and range, so that the
node declares each parameter with a description, and :func:`load_params_file`
reads a ``ros__parameters`` YAML file without ROS.

Not every accepted name is a parameter a user sets one by one
(``docs/parameters.md``): :data:`PARAMETER_GROUPS` puts them in the order a
user meets them, :func:`declared_parameters` names the ones the node declares
for a rule (its own rule's, not the seven others'), and :data:`SONAR_MODEL`
the sonar model's, which come as a whole from a file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Mapping, NamedTuple

from dyngrid_ros.core.params import param, ParamError, ParamSet, ParamSpec, unknown_names
from dyngrid_ros.core.ring import PIONEER_16, ring_from_lists, SensorPose
from dyngrid_ros.core.rules import rule_class, RULES
from dyngrid_ros.core.sonar import SonarParams

__all__ = ['FLOAT_LIST', 'GridParams', 'MapperConfig', 'NODE_NAME', 'NODE_PARAMETERS',
           'PARAMETER_GROUPS', 'PARAMS_FILE', 'ParamInfo', 'RULE_PARAMETERS', 'SONAR_MODEL',
           'STRING_LIST', 'declared_parameters', 'dump_params_yaml', 'listed_in',
           'load_params_file', 'shipped_path']

NODE_NAME = 'dyngrid_mapper'
#: The type of the list parameters in :data:`NODE_PARAMETERS` (compare with ``==``).
FLOAT_LIST = list[float]
STRING_LIST = list[str]

#: Parameters whose change at run time needs a fresh grid (SPEC §8).
GEOMETRY = ('rule', 'resolution', 'size')


class ParamInfo(NamedTuple):
    """
    One node parameter: its type, default and contract.

    ``kind`` is ``bool``, ``int``, ``float``, ``str``, :data:`FLOAT_LIST` or
    :data:`STRING_LIST`.
    """

    kind: Any
    default: Any
    spec: ParamSpec

    @property
    def is_list(self) -> bool:
        return self.kind in (FLOAT_LIST, STRING_LIST)


@dataclass(frozen=True)
class GridParams(ParamSet):
    """The mapper's own scalar parameters (no prefix)."""

    rule: str = param('differential', "cell update rule; nav2 = nav2 RangeSensorLayer's "
                      'model, ported (a baseline)', choices=tuple(RULES))
    resolution: float = param(0.05, 'cell side (m)', low=0.005, high=5.0)
    size: float = param(10.0, 'side of the square robot-centred window (m)',
                        low=0.1, high=200.0)
    publish_rate: float = param(10.0, 'rate of the local_map publication (Hz)',
                                low=0.0, high=1000.0, low_open=True)
    forgetting_period: float = param(1.0, 'seconds between two forgetting steps',
                                     low=0.0, high=3600.0, low_open=True)
    odom_tolerance: float = param(
        0.2, 'how much newer than the last odometry (s) a reading may be and still be used',
        low=0.0, high=60.0)
    map_frame: str = param('odom', 'frame of the published grid (the odometry frame)')
    odom_topic: str = param('odom', 'nav_msgs/Odometry topic')

    def _check_together(self) -> None:
        n = round(self.size / self.resolution)
        if not 3 <= n <= 4000:
            self._refuse(
                f'size={self.size} and resolution={self.resolution} are not allowed: '
                f'expected 3 to 4000 cells per side, got {n}')
        if not self.map_frame:
            self._refuse("map_frame='' is not allowed: expected a frame name")
        if not self.odom_topic:
            self._refuse("odom_topic='' is not allowed: expected a topic name")


_DEFAULT_TOPICS = tuple(f'sonar_{i}' for i in range(len(PIONEER_16)))

_LIST_PARAMETERS: dict[str, ParamInfo] = {
    'sensor_x': ParamInfo(FLOAT_LIST, [s.x for s in PIONEER_16], ParamSpec(
        'x (m) of each sonar in the base frame, one per sonar topic')),
    'sensor_y': ParamInfo(FLOAT_LIST, [s.y for s in PIONEER_16], ParamSpec(
        'y (m) of each sonar in the base frame, one per sonar topic')),
    'sensor_yaw': ParamInfo(FLOAT_LIST, [s.yaw for s in PIONEER_16], ParamSpec(
        'yaw (rad) of each sonar in the base frame, one per sonar topic')),
    'sonar_topics': ParamInfo(STRING_LIST, list(_DEFAULT_TOPICS), ParamSpec(
        'sensor_msgs/Range topics, in the order of sensor_x/_y/_yaw')),
    'sonar_frames': ParamInfo(STRING_LIST, [], ParamSpec(
        'for a driver that publishes every sonar on one Range topic (sonar_topics: that one '
        'topic): the header.frame_id of each sonar, in the order of sensor_x/_y/_yaw; empty: '
        'one topic per sonar')),
}


def _node_parameters() -> dict[str, ParamInfo]:
    out: dict[str, ParamInfo] = {}
    for cls in (GridParams, SonarParams, *(r.Params for r in RULES.values())):
        for name, (kind, default, spec) in cls.specs().items():
            out[cls.qualified(name)] = ParamInfo(kind, default, spec)
    out.update(_LIST_PARAMETERS)
    return out


#: Every node parameter: name -> (type, default, spec), in declaration order.
NODE_PARAMETERS: dict[str, ParamInfo] = _node_parameters()

#: Each rule's own parameters (``majority.memory``, ...), by rule name.
RULE_PARAMETERS: dict[str, tuple[str, ...]] = {
    name: tuple(rule.Params.qualified(n) for n in rule.Params.specs())
    for name, rule in RULES.items()}

#: The sonar model's parameters (``sonar.*``): set as a whole from a file, read-only in the node.
SONAR_MODEL: tuple[str, ...] = tuple(SonarParams.qualified(n) for n in SonarParams.specs())

_GRID_GROUP = ('rule', 'resolution', 'size', 'map_frame')
_RATES_GROUP = ('publish_rate', 'forgetting_period')

#: The node's parameters as a user meets them: (heading, names), in order. The mapper's
#: own that are neither the grid's nor rates are its inputs': topics and ring.
PARAMETER_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('the rule and the grid', _GRID_GROUP),
    ('rates', _RATES_GROUP),
    ('topics and ring', tuple(n for n in (*GridParams.specs(), *_LIST_PARAMETERS)
                              if n not in _GRID_GROUP + _RATES_GROUP)),
    *((f"the {name} rule's own (declared while rule is {name})", names)
      for name, names in RULE_PARAMETERS.items()),
    ("the sonar model's (read-only: set as a whole from a params file, the shipped default "
     'if none; docs/parameters.md)', SONAR_MODEL),
)


def declared_parameters(rule: str) -> dict[str, ParamInfo]:
    """
    Give the parameters the node declares while ``rule`` is selected.

    The parameters of the other rules are accepted (from a params file) but not
    declared; an unknown ``rule`` declares no rule's.
    """
    others = {n for name, names in RULE_PARAMETERS.items() if name != rule for n in names}
    return {n: info for n, info in NODE_PARAMETERS.items() if n not in others}


@dataclass(frozen=True)
class MapperConfig:
    """
    Everything the mapper pipeline needs, validated on construction.

    ``rule_params`` None means the selected rule's defaults.
    ``inactive_rule_params`` keeps the (validated) parameters of the other
    rules, so that a change of ``rule`` picks up what was set for the new one.
    """

    rule: str = 'differential'
    rule_params: ParamSet | None = None
    resolution: float = 0.05
    size: float = 10.0
    publish_rate: float = 10.0
    forgetting_period: float = 1.0
    odom_tolerance: float = 0.2
    map_frame: str = 'odom'
    sonar: SonarParams = field(default_factory=SonarParams)
    sensors: tuple[SensorPose, ...] = PIONEER_16
    sonar_topics: tuple[str, ...] = _DEFAULT_TOPICS
    odom_topic: str = 'odom'
    sonar_frames: tuple[str, ...] = ()
    inactive_rule_params: tuple[ParamSet, ...] = ()

    def __post_init__(self) -> None:
        scalars = GridParams(**{f: getattr(self, f) for f in GridParams.specs()})
        for name, value in scalars.as_dict().items():
            object.__setattr__(self, name, value)
        params_class = rule_class(self.rule).Params
        if self.rule_params is None:
            object.__setattr__(self, 'rule_params', params_class())
        elif not isinstance(self.rule_params, params_class):
            raise ParamError(
                f'rule={self.rule!r} needs {params_class.__name__}, '
                f'got {type(self.rule_params).__name__}')
        if not isinstance(self.sonar, SonarParams):
            raise ParamError(f'sonar needs SonarParams, got {type(self.sonar).__name__}')
        try:
            sensors = ring_from_lists([s[0] for s in self.sensors], [s[1] for s in self.sensors],
                                      [s[2] for s in self.sensors])
        except (ValueError, TypeError, IndexError) as error:
            raise ParamError(f'sensor_x, sensor_y, sensor_yaw: {error}') from None
        object.__setattr__(self, 'sensors', sensors)
        topics = tuple(self.sonar_topics)
        frames = tuple(self.sonar_frames)
        if frames:
            if (len(frames) != len(sensors) or len(set(frames)) != len(frames)
                    or not all(isinstance(f, str) and f for f in frames)):
                raise ParamError(
                    f'sonar_frames has {len(frames)} frame ids ({len(set(frames))} distinct): '
                    f'expected {len(sensors)} distinct non-empty ids, one per sensor of '
                    'sensor_x/_y/_yaw')
            if len(topics) != 1 or not (isinstance(topics[0], str) and topics[0]):
                raise ParamError(
                    f'sonar_topics has {len(topics)} names: with sonar_frames, expected the '
                    'one Range topic that carries every sonar')
            object.__setattr__(self, 'sonar_frames', frames)
        elif len(topics) != len(sensors) or not all(isinstance(t, str) and t for t in topics):
            raise ParamError(
                f'sonar_topics has {len(topics)} names: expected {len(sensors)} non-empty '
                'names, one per sensor of sensor_x/_y/_yaw')
        object.__setattr__(self, 'sonar_topics', topics)
        # Defaults need not be kept: params_of gives them anyway.
        inactive = tuple(p for p in self.inactive_rule_params
                         if not isinstance(p, params_class) and p != type(p)())
        object.__setattr__(self, 'inactive_rule_params', inactive)

    @property
    def cells_per_side(self) -> int:
        return max(1, int(round(self.size / self.resolution)))

    def params_of(self, rule: str) -> ParamSet:
        """Return the parameters this configuration holds for ``rule`` (defaults if none)."""
        params_class = rule_class(rule).Params
        if isinstance(self.rule_params, params_class):
            return self.rule_params
        for params in self.inactive_rule_params:
            if isinstance(params, params_class):
                return params
        return params_class()

    def needs_fresh_grid(self, other: MapperConfig) -> bool:
        """Whether going from this configuration to ``other`` needs a new grid."""
        return any(getattr(self, name) != getattr(other, name) for name in GEOMETRY) or (
            self.rule_params != other.rule_params)

    # -- node parameters ----------------------------------------------------

    def to_parameters(self) -> dict[str, Any]:
        """Every node parameter name with its value (lists as lists)."""
        out: dict[str, Any] = {}
        for name in GridParams.specs():
            out[name] = getattr(self, name)
        for name, value in self.sonar.as_dict().items():
            out[SonarParams.qualified(name)] = value
        for rule in RULES.values():
            params = self.params_of(rule.name)
            for name, value in params.as_dict().items():
                out[params.qualified(name)] = value
        out['sensor_x'] = [s.x for s in self.sensors]
        out['sensor_y'] = [s.y for s in self.sensors]
        out['sensor_yaw'] = [s.yaw for s in self.sensors]
        out['sonar_topics'] = list(self.sonar_topics)
        out['sonar_frames'] = list(self.sonar_frames)
        return {name: out[name] for name in NODE_PARAMETERS}

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any],
                        base: MapperConfig | None = None) -> MapperConfig:
        """
        Build from flat node parameter names over ``base`` (the defaults when None).

        Every value is validated, including the parameters of the rules not
        selected.

        :raises ParamError: naming the first bad or unknown parameter.

        """
        unknown = [name for name in values if name not in NODE_PARAMETERS]
        if unknown:
            raise unknown_names(unknown, list(NODE_PARAMETERS), listed_in())
        merged = (base or cls()).to_parameters()
        merged.update(values)
        scalars = GridParams.from_mapping({n: merged[n] for n in GridParams.specs()})
        sonar = SonarParams.from_mapping(
            {n: merged[SonarParams.qualified(n)] for n in SonarParams.specs()})
        rule_sets = {}
        for rule in RULES.values():
            p = rule.Params
            rule_sets[rule.name] = p.from_mapping(
                {n: merged[p.qualified(n)] for n in p.specs()})
        lists = {}
        for name, info in _LIST_PARAMETERS.items():
            value = merged[name]
            if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
                raise ParamError(f'{name}={value!r} is not allowed: expected a list')
            item = str if info.kind == STRING_LIST else float
            converted = []
            for v in value:
                if item is float and (isinstance(v, bool) or not isinstance(v, (int, float))):
                    raise ParamError(f'{name}={list(value)!r} is not allowed: expected numbers')
                if item is str and not isinstance(v, str):
                    raise ParamError(f'{name}={list(value)!r} is not allowed: expected strings')
                converted.append(item(v))
            lists[name] = converted
        try:
            sensors = ring_from_lists(lists['sensor_x'], lists['sensor_y'], lists['sensor_yaw'])
        except ValueError as error:
            raise ParamError(str(error)) from None
        return cls(rule=scalars.rule, rule_params=rule_sets[scalars.rule],
                   resolution=scalars.resolution, size=scalars.size,
                   publish_rate=scalars.publish_rate,
                   forgetting_period=scalars.forgetting_period,
                   odom_tolerance=scalars.odom_tolerance, map_frame=scalars.map_frame,
                   sonar=sonar, sensors=sensors, sonar_topics=tuple(lists['sonar_topics']),
                   odom_topic=scalars.odom_topic, sonar_frames=tuple(lists['sonar_frames']),
                   inactive_rule_params=tuple(
                       p for name, p in rule_sets.items() if name != scalars.rule))


PACKAGE = 'dyngrid_ros'
#: The parameters file shipped with the package, relative to its share directory.
PARAMS_FILE = 'config/pioneer16.yaml'


def shipped_path(relative: str = PARAMS_FILE) -> str:
    """
    Give the path of a file the package installs (``config/pioneer16.yaml``), as it is here.

    The package's share directory when ROS knows the package
    (``ament_index_python``, an installed or colcon-built package), else the
    file in the package's source tree (an editable install), else the path
    relative to the share directory.
    """
    try:
        from ament_index_python.packages import (get_package_share_directory,
                                                 PackageNotFoundError)
    except ImportError:
        pass
    else:
        try:
            return str(Path(get_package_share_directory(PACKAGE)) / relative)
        except (PackageNotFoundError, OSError):     # OSError: no AMENT_PREFIX_PATH at all
            pass
    source = Path(__file__).resolve().parents[2] / relative
    if source.exists():
        return str(source)
    return f'share/{PACKAGE}/{relative}'


def listed_in() -> str:
    """Say where the known parameter names are listed, with the installed file's path."""
    return f'mapper --help and {shipped_path()}'


def load_params_file(path: str | Path, node_name: str = NODE_NAME) -> dict[str, Any]:
    """
    Read a ``ros__parameters`` YAML file as ROS does, without ROS.

    The parameters under ``/**`` apply first, then those under the node's
    name (with or without a leading slash or namespace). Nested dictionaries
    become dotted names (``majority: {memory: 12}`` is ``majority.memory``).

    :raises ParamError: if the file cannot be read or has no parameters for the node.

    """
    import yaml

    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as error:
        raise ParamError(f'cannot read parameters file {str(path)!r}: {error.strerror}') from None
    except yaml.YAMLError as error:
        line = getattr(getattr(error, 'problem_mark', None), 'line', None)
        where = f' at line {line + 1}' if line is not None else ''
        raise ParamError(f'parameters file {str(path)!r} is not valid YAML{where}') from None
    if not isinstance(document, dict):
        raise ParamError(f'parameters file {str(path)!r} holds no node parameters')
    out: dict[str, Any] = {}
    found = False
    keys = ['/**'] + [k for k in document if isinstance(k, str) and k != '/**'
                      and k.strip('/').split('/')[-1] == node_name]
    for key in keys:
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ParamError(
                f'parameters file {str(path)!r}: {key!r} has no ros__parameters section')
        found = True
        _flatten(section['ros__parameters'] or {}, '', out)
    if not found:
        raise ParamError(
            f'parameters file {str(path)!r} has no section for {node_name!r} or "/**"')
    return out


def _flatten(section: Mapping[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for name, value in section.items():
        key = f'{prefix}{name}'
        if isinstance(value, dict):
            _flatten(value, key + '.', out)
        else:
            out[key] = value


def dump_params_yaml(config: MapperConfig | None = None, node_name: str = NODE_NAME) -> str:
    """
    Write the configuration as a ``ros__parameters`` YAML file (doubles written ``5.0``).

    Parameters are nested by prefix, as ``config/pioneer16.yaml`` has them (an empty list,
    which ROS cannot type, left out: its default),
    under ``/**/<node_name>``: the node's under any namespace, as rcl matches it.
    """
    values = (config or MapperConfig()).to_parameters()
    lines = [f'/**/{node_name}:', '  ros__parameters:']
    groups: dict[str, list[str]] = {}
    for name, value in values.items():
        if isinstance(value, (list, tuple)) and not value:
            continue        # ROS cannot type an empty list: left at its default (empty)
        prefix, _, leaf = name.rpartition('.')
        text = f'{leaf}: {_yaml_value(value, NODE_PARAMETERS[name].kind)}'
        description = NODE_PARAMETERS[name].spec.description
        groups.setdefault(prefix, []).append(f'# {description}')
        groups[prefix].append(text)
    for line in groups.pop(''):
        lines.append('    ' + line)
    for prefix, group in groups.items():
        lines.append(f'    {prefix}:')
        lines.extend('      ' + line for line in group)
    return '\n'.join(lines) + '\n'


def _yaml_value(value: Any, kind: Any) -> str:
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_value(v, float if kind == FLOAT_LIST else str)
                               for v in value) + ']'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            return '.nan' if math.isnan(value) else ('.inf' if value > 0 else '-.inf')
        mantissa, e, exponent = repr(value).partition('e')
        if '.' not in mantissa:
            mantissa += '.0'
        return mantissa + e + exponent
    if kind is int:
        return str(int(value))
    return "'" + str(value).replace("'", "''") + "'"
