"""README's topic and key-parameter tables, and docs/PARAMETERS.md, match the code."""

from pathlib import Path
import re

from mrac_altitude.ros.topics import SENSOR_TOPIC_TYPES, TOPIC_TYPES
import pytest
from ros_harness import new_domain

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()
PARAMETERS_PAGE = ROOT / 'docs' / 'PARAMETERS.md'
REGENERATE = 'python -m mrac_altitude.tools.paramdoc > docs/PARAMETERS.md'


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
    for topic, msg_type in {**TOPIC_TYPES, **SENSOR_TOPIC_TYPES}.items():
        assert rows.get(topic) == msg_type, topic


@pytest.fixture(scope='module')
def generated():
    """Return the parameter page generated from the nodes' descriptors (own domain)."""
    from mrac_altitude.tools.paramdoc import parameter_page
    return parameter_page(new_domain())


def node_rows(page: str) -> dict:
    """Return {node: {parameter: row cells}} of the page's '## `node`' tables."""
    out, node = {}, None
    for line in page.splitlines():
        if line.startswith('## `'):
            node = line.strip('#` ')
            out[node] = {}
        elif node and line.startswith('| `'):
            cells = [c.strip() for c in line.strip('|').split(' | ')]
            out[node][cells[0].strip('`')] = cells
    return out


@pytest.fixture(scope='module')
def declared(generated):
    return {node: set(rows) for node, rows in node_rows(generated).items()}


def test_the_parameter_page_is_what_the_descriptors_generate(generated):
    assert PARAMETERS_PAGE.read_text() == generated, f'regenerate it: {REGENERATE}'


def test_every_node_has_its_parameter_table(declared):
    assert set(declared) == {'plant', 'baseline', 'augmenter', 'estimator', 'recorder'}
    assert all(declared.values())


def test_key_parameters_are_declared_with_the_defaults_the_readme_gives(generated):
    rows = node_rows(generated)
    start = README.index('### Key parameters')
    key = [[c.strip() for c in line.strip('|').split(' | ')]
           for line in README[start:].split('\n## ')[0].splitlines()
           if line.startswith('| ') and not line.startswith('| node')]
    assert len(key) >= 10
    for node, name, default, _ in key:
        assert name.strip('`') in rows[node], (node, name)
        assert rows[node][name.strip('`')][1] == default, (node, name)


def test_config_file_sets_only_declared_parameters(declared):
    text = (ROOT / 'config' / 'mrac_altitude.yaml').read_text()
    for block in re.split(r'^/\*\*/', text, flags=re.M)[1:]:
        name = block.split(':')[0]
        keys = set(re.findall(r'^    (\w+):', block, flags=re.M))
        assert keys <= declared[name], keys - declared[name]


def test_the_two_commands_are_the_main_job_and_the_tests_and_ci_runs_the_tests():
    block = README.split('## The two commands', 1)[1].split('```bash\n', 1)[1].split('```')[0]
    commands = [line.split('#')[0].strip() for line in block.splitlines() if line.strip()]
    assert commands == ['bash scripts/demo.sh', 'bash scripts/test.sh']
    assert 'bash scripts/test.sh' in (ROOT / '.ci' / 'run').read_text()
