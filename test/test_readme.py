"""README's topic and parameter tables match the code."""

import os
from pathlib import Path
import re

from mrac_altitude.ros.topics import TOPIC_TYPES
import pytest
from ros_harness import new_domain

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def table_after(heading: str) -> list:
    """Rows (first cell, unquoted) of the first table after a heading line."""
    start = README.index(heading)
    rows = []
    for line in README[start:].splitlines()[1:]:
        if line.startswith('|'):
            cells = [c.strip() for c in line.strip('|').split('|')]
            if cells[0] not in ('parameter', 'topic') and not set(cells[0]) <= {'-'}:
                rows.append(cells)
        elif rows:
            break
    return rows


def test_topic_table_lists_every_interface_topic_with_its_type():
    rows = {r[0].strip('`'): r[1] for r in table_after('### Topics')}
    for topic, msg_type in TOPIC_TYPES.items():
        assert rows.get(topic) == msg_type, topic


@pytest.fixture(scope='module')
def declared(tmp_path_factory):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.parameter import Parameter
    from mrac_altitude.nodes.augmenter import AugmenterNode
    from mrac_altitude.nodes.baseline import BaselineNode
    from mrac_altitude.nodes.plant import PlantNode
    from mrac_altitude.nodes.recorder import RecorderNode
    rclpy.init(domain_id=new_domain())
    out = {}
    try:
        for cls in (PlantNode, BaselineNode, AugmenterNode):
            node = cls()
            out[node.get_name()] = set(node._parameters)
            node.destroy_node()
        bag = str(tmp_path_factory.mktemp('bag') / 'b')
        node = RecorderNode(parameter_overrides=[Parameter('output', value=bag)])
        out['recorder'] = set(node._parameters)
        node.close()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    builtin = {'use_sim_time', 'start_type_description_service'}
    return {k: v - builtin for k, v in out.items()}


@pytest.mark.parametrize('node', ['plant', 'baseline', 'augmenter', 'recorder'])
def test_parameter_tables_match_the_declared_parameters(declared, node):
    documented = {r[0].strip('`') for r in table_after(f'#### `{node}`')}
    assert documented == declared[node]


def test_config_file_sets_only_declared_parameters(declared):
    text = (ROOT / 'config' / 'mrac_altitude.yaml').read_text()
    for block in re.split(r'^/\*\*/', text, flags=re.M)[1:]:
        name = block.split(':')[0]
        keys = set(re.findall(r'^    (\w+):', block, flags=re.M))
        assert keys <= declared[name], keys - declared[name]
