"""MapperConfig, the node's parameters and config/pioneer16.yaml (SPEC §6, §8)."""

from __future__ import annotations

import math
from pathlib import Path

from dyngrid_ros.core.config import (declared_parameters, dump_params_yaml, FLOAT_LIST,
                                     load_params_file, MapperConfig, NODE_PARAMETERS,
                                     PARAMETER_GROUPS, RULE_PARAMETERS, SONAR_MODEL, STRING_LIST)
from dyngrid_ros.core.mapper import Mapper
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.ring import PIONEER_16
from dyngrid_ros.core.rules import RULES
from dyngrid_ros.core.rules.majority import MajorityParams
from dyngrid_ros.core.sonar import SonarParams
import pytest
import yaml

PIONEER_YAML = Path(__file__).resolve().parents[2] / 'config' / 'pioneer16.yaml'
SONAR_YAML = Path(__file__).resolve().parents[2] / 'config' / 'sonar_default.yaml'


def _shipped() -> dict:
    """Read the robot's file and the sonar model's, as the node does: one after the other."""
    return load_params_file(PIONEER_YAML) | load_params_file(SONAR_YAML)


def test_the_robot_file_and_the_sonar_model_file_share_no_parameter():
    assert set(load_params_file(SONAR_YAML)) == set(SONAR_MODEL)
    # sonar_frames: an empty list by default, which has no type in a ROS parameter file.
    assert (set(load_params_file(PIONEER_YAML))
            == set(NODE_PARAMETERS) - set(SONAR_MODEL) - {'sonar_frames'})


def test_pioneer16_yaml_holds_every_default():
    values = _shipped()
    # An empty list has no type in a ROS parameter file: such a default is left out.
    unset = {n for n, info in NODE_PARAMETERS.items() if info.default == []}
    assert unset == {'sonar_frames'}
    assert set(values) == set(NODE_PARAMETERS) - unset
    assert MapperConfig.from_parameters(values) == MapperConfig()
    assert values == {n: v for n, v in MapperConfig().to_parameters().items() if n not in unset}
    config = MapperConfig.from_parameters(values)
    assert config.sensors == PIONEER_16 and len(config.sonar_topics) == 16
    assert config.rule == 'differential' and config.size == 10.0 and config.resolution == 0.05


def test_pioneer16_yaml_writes_doubles_as_doubles():
    # Doubles written as doubles, 5.0, not 5 (the node takes 5 too; rclpy alone would not).
    values = _shipped()
    for name, info in NODE_PARAMETERS.items():
        if info.default == []:
            continue                    # left out: see test_pioneer16_yaml_holds_every_default
        value = values[name]
        if info.kind is float:
            assert type(value) is float, name
        elif info.kind == FLOAT_LIST:
            assert all(type(v) is float for v in value), name
        elif info.kind is int:
            assert type(value) is int, name
        elif info.kind == STRING_LIST:
            assert all(isinstance(v, str) for v in value), name
        else:
            assert type(value) is info.kind, name


def test_pioneer16_yaml_drives_the_pipeline_without_ros():
    mapper = Mapper(MapperConfig.from_parameters(_shipped()))
    mapper.add_odometry(0.0, 0.0, 0.0, 0.0)
    assert mapper.add_range(0.0, 3, 1.5, field_of_view=0.5, min_range=0.1,
                            max_range=5.0) == 'echo'
    assert mapper.occupancy().width == 200


def test_yaml_round_trip_of_a_changed_configuration(tmp_path):
    config = MapperConfig.from_parameters({
        'rule': 'majority', 'majority.memory': 12, 'majority.saturation_th': 9,
        'differential.speed': 0.25, 'resolution': 0.1, 'size': 6.0, 'map_frame': 'map',
        'sonar.beam': 'axis', 'sonar.arc_width': 0.2, 'sonar.field_of_view': 0.3,
        'sensor_x': [0.1, -0.1], 'sensor_y': [0.0, 0.0], 'sensor_yaw': [0.0, math.pi],
        'sonar_topics': ['front', 'rear'], 'odom_tolerance': 0.5, 'fuzzy.union': 'max'})
    path = tmp_path / 'params.yaml'
    path.write_text(dump_params_yaml(config))
    again = MapperConfig.from_parameters(load_params_file(path))
    assert again == config
    assert again.rule_params == MajorityParams(memory=12, saturation_th=9)
    assert again.params_of('differential').speed == 0.25
    assert again.params_of('fuzzy').union == 'max'
    assert again.to_parameters() == config.to_parameters()


def test_parameters_round_trip_and_cover_every_name():
    config = MapperConfig(rule='evidence', sonar=SonarParams(evidence_profile='tapered'))
    values = config.to_parameters()
    assert list(values) == list(NODE_PARAMETERS)
    assert MapperConfig.from_parameters(values) == config
    for name, info in NODE_PARAMETERS.items():
        assert info.spec.description, name
        if not info.is_list:
            assert info.spec.check(name, info.default, info.kind) == info.default


def test_the_groups_hold_every_parameter_once_and_a_rule_declares_its_own_only():
    grouped = [n for _, names in PARAMETER_GROUPS for n in names]
    assert sorted(grouped) == sorted(NODE_PARAMETERS)
    for rule, names in RULE_PARAMETERS.items():
        declared = declared_parameters(rule)
        assert set(names) <= set(declared)
        others = {n for other, ns in RULE_PARAMETERS.items() if other != rule for n in ns}
        assert not others & set(declared)
        assert set(declared) | others == set(NODE_PARAMETERS)
    # An unknown rule (refused by the configuration) declares no rule's parameters.
    assert not set(declared_parameters('bogus')) & {n for ns in RULE_PARAMETERS.values()
                                                    for n in ns}


def test_rule_params_of_other_rules_are_kept_for_a_later_switch():
    config = MapperConfig.from_parameters({'majority.memory': 20})
    assert config.rule == 'differential'
    switched = MapperConfig.from_parameters({'rule': 'majority'}, base=config)
    assert switched.rule_params.memory == 20
    assert config.needs_fresh_grid(switched)
    assert not config.needs_fresh_grid(MapperConfig.from_parameters(
        {'publish_rate': 2.0}, base=config))


@pytest.mark.parametrize('values, name', [
    ({'resolution': -0.05}, 'resolution'),
    ({'resolution': 'fine'}, 'resolution'),
    ({'size': 0.0}, 'size'),
    ({'size': 1000.0, 'resolution': 0.01}, 'size'),
    ({'publish_rate': 0.0}, 'publish_rate'),
    ({'forgetting_period': -1.0}, 'forgetting_period'),
    ({'odom_tolerance': -0.1}, 'odom_tolerance'),
    ({'rule': 'bayes'}, 'rule'),
    ({'map_frame': ''}, 'map_frame'),
    ({'majority.memory': 0}, 'majority.memory'),
    ({'majority.noise_th': 9}, 'majority.noise_th'),
    ({'probabilistic.p_occ': 0.4}, 'probabilistic.p_occ'),
    ({'differential.speed': 1.5}, 'differential.speed'),
    ({'fuzzy.union': 'min'}, 'fuzzy.union'),
    ({'histogramic.cv_max': 2.5}, 'histogramic.cv_max'),
    ({'sonar.beam': 'fan'}, 'sonar.beam'),
    ({'sonar.arc_width': -1.0}, 'sonar.arc_width'),
    ({'sonar.clear_on_max_reading': 'maybe'}, 'sonar.clear_on_max_reading'),
    ({'sensor_x': [0.0] * 15}, 'sensor_x'),
    ({'sensor_yaw': [math.nan] * 16}, 'sensor'),
    ({'sensor_x': 'front'}, 'sensor_x'),
    ({'sensor_y': ['a'] * 16}, 'sensor_y'),
    ({'sonar_topics': ['a', 'b']}, 'sonar_topics'),
    ({'sonar_topics': [''] * 16}, 'sonar_topics'),
    ({'majority.memroy': 3}, 'majority.memroy'),
])
def test_bad_values_name_the_parameter(values, name):
    with pytest.raises(ParamError, match=name.replace('.', r'\.')) as error:
        MapperConfig.from_parameters(values)
    assert '\n' not in str(error.value)


@pytest.mark.parametrize('name, guess', [
    ('majoraty.memory', 'majority.memory'),
    ('resolutoin', 'resolution'),
    ('sonar.arcwidth', 'sonar.arc_width'),
    ('memory', 'majority.memory'),
    ('transition', 'markov.transition'),
    ('decay', 'probabilistic.decay, evidence.decay, fuzzy.decay or histogramic.decay'),
])
def test_a_misspelt_parameter_gets_the_known_name_it_is_close_to(name, guess):
    with pytest.raises(ParamError) as error:
        MapperConfig.from_parameters({name: 3})
    assert f'unknown parameter {name} (did you mean {guess}?): refused' in str(error.value)
    assert 'mapper --help' in str(error.value)


def test_bad_rule_params_of_an_unselected_rule_are_still_refused():
    with pytest.raises(ParamError, match='evidence.m_occ'):
        MapperConfig.from_parameters({'rule': 'majority', 'evidence.m_occ': 1.5})


def test_every_rule_has_its_parameters_declared():
    for name, rule in RULES.items():
        for field in rule.Params.specs():
            assert f'{name}.{field}' in NODE_PARAMETERS


def test_load_params_file_wildcard_node_section_and_nesting(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'size': 6.0, 'rule': 'fuzzy'}},
        '/robot/dyngrid_mapper': {'ros__parameters': {
            'rule': 'majority', 'majority': {'memory': 14}, 'sonar': {'beam': 'axis'}}},
        'other_node': {'ros__parameters': {'rule': 'evidence'}}}))
    values = load_params_file(path)
    assert values == {'size': 6.0, 'rule': 'majority', 'majority.memory': 14,
                      'sonar.beam': 'axis'}
    config = MapperConfig.from_parameters(values)
    assert config.rule_params.memory == 14 and config.sonar.beam == 'axis'


@pytest.mark.parametrize('text, match', [
    (None, 'cannot read'),
    ('dyngrid_mapper: [unclosed', 'not valid YAML'),
    ('other: {ros__parameters: {size: 1.0}}', 'no section'),
    ('dyngrid_mapper: {size: 1.0}', 'ros__parameters'),
    ('- 1\n- 2\n', 'no node parameters'),
])
def test_load_params_file_errors_are_one_line(tmp_path, text, match):
    path = tmp_path / 'p.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ParamError, match=match) as error:
        load_params_file(path)
    assert '\n' not in str(error.value)


def test_config_defaults_are_the_spec():
    config = MapperConfig()
    assert (config.rule, config.resolution, config.size, config.publish_rate,
            config.forgetting_period, config.odom_tolerance, config.map_frame,
            config.odom_topic) == ('differential', 0.05, 10.0, 10.0, 1.0, 0.2, 'odom', 'odom')
    assert config.sonar == SonarParams()
    assert config.sonar_topics == tuple(f'sonar_{i}' for i in range(16))
    assert isinstance(config.rule_params, RULES['differential'].Params)
