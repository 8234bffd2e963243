"""One home for start-up settings: the launch file, bringup and the composed loop agree."""

from pathlib import Path
import sys
import types

from mrac_altitude.nodes import loop
from mrac_altitude.ros import startup
from mrac_altitude.tools import bringup
import pytest

ROOT = Path(__file__).resolve().parents[1]


def ros_params(cmd: list) -> dict:
    """Return {name: text} of the ``-p name:=value`` options of a command line."""
    return dict(cmd[i + 1].split(':=', 1) for i, arg in enumerate(cmd) if arg == '-p')


def bringup_ns(*args: str):
    return bringup.build_parser().parse_args(list(args))


@pytest.mark.parametrize('args', [(), ('--lockstep',), ('--record', 'BAG', '--exit-at-end'),
                                  ('--lockstep', '--record', 'BAG', '--storage', 'sqlite3',
                                   '--adaptation', 'off', '--scenario', 'S.yaml')])
def test_bringup_and_the_composed_loop_set_the_same_parameters(args):
    separate = bringup.node_commands(bringup_ns(*args))
    composed = loop.overrides(loop.build_parser().parse_args(list(args)))
    assert list(separate) == list(composed)          # same nodes, the recorder first
    for name, cmd in separate.items():
        assert cmd[:4] == [sys.executable, '-m', 'mrac_altitude', name]
        given = {p.name: startup.ros_arg(p.name, p.value).split(':=', 1)[1]
                 for p in composed[name]}
        # bringup also gives the lockstep choice when it is false, as the launch file does.
        assert ros_params(cmd) == {**{k: startup.ros_arg(k, v).split(':=', 1)[1] for k, v in
                                      startup.clock_parameters('--lockstep' in args)[name]
                                      .items()}, **given}, name


def test_the_estimator_is_started_when_asked_with_the_plants_scenario():
    assert 'estimator' not in bringup.node_commands(bringup_ns('--scenario', 'S.yaml'))
    cmd = bringup.node_commands(bringup_ns('--lockstep', '--estimator', '--scenario', 'S.yaml'))
    assert ros_params(cmd['estimator']) == {'use_sim_time': 'true', 'scenario': 'S.yaml'}
    ns = loop.build_parser().parse_args(['--estimator'])
    assert 'estimator' in loop.overrides(ns)
    composed = bringup.node_commands(bringup_ns('--composed', '--estimator'))['loop']
    assert '--estimator' in composed[:composed.index('--ros-args')]


def test_a_recorded_start_waits_the_same_in_both_layouts():
    plant = bringup.node_commands(bringup_ns('--record', 'BAG'))['plant']
    assert ros_params(plant)['start_delay'] == str(startup.RECORDED_START['start_delay'])
    composed = {p.name: p.value for p in loop.overrides(
        loop.build_parser().parse_args(['--record', 'BAG']))['plant']}
    assert {k: composed[k] for k in startup.RECORDED_START} == startup.RECORDED_START
    composed_cmd = bringup.node_commands(bringup_ns('--composed', '--record', 'BAG'))
    assert composed_cmd['loop'][:4] == [sys.executable, '-m', 'mrac_altitude', 'loop']
    assert Path(bringup_ns().params_file).parts[-2:] == startup.PARAMS_FILE


class FakeNode:
    """Stand-in of launch_ros.actions.Node: keeps its keyword arguments."""

    def __init__(self, **kwargs) -> None:
        self.kwargs = kwargs


def test_the_launch_file_declares_the_shared_arguments_nodes_and_clock(monkeypatch):
    # launch_ros is not on PyPI: fakes of the few names the launch file uses.
    record = types.SimpleNamespace
    fakes = {
        'ament_index_python.packages': {'get_package_share_directory': lambda pkg: '/share'},
        'launch': {'LaunchDescription': lambda entities: list(entities)},
        'launch.actions': {'DeclareLaunchArgument': lambda name, **kw: record(arg=name, **kw)},
        'launch.conditions': {'IfCondition': lambda c: ('if', c),
                              'UnlessCondition': lambda c: ('unless', c)},
        'launch.substitutions': {'LaunchConfiguration': lambda name: f'$({name})',
                                 'AndSubstitution': lambda a, b: f'{a} and {b}',
                                 'NotSubstitution': lambda a: f'not {a}'},
        'launch_ros.actions': {'Node': FakeNode},
    }
    for name in ('ament_index_python', 'launch_ros'):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    for name, attrs in fakes.items():
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**attrs))
    text = (ROOT / 'launch' / 'mrac_altitude.launch.py').read_text()
    scope = {}
    exec(compile(text, 'mrac_altitude.launch.py', 'exec'), scope)
    entities = scope['generate_launch_description']()
    args = {e.arg: (e.default_value, e.description) for e in entities if hasattr(e, 'arg')}
    assert args == startup.LAUNCH_ARGUMENTS
    nodes = [e.kwargs for e in entities if isinstance(e, FakeNode)]
    params = '/share/' + '/'.join(startup.PARAMS_FILE)
    separate = {n['executable']: n for n in nodes if n['condition'][0] == 'unless'}
    assert list(separate) == list(startup.LOOP_NODES)
    estimator = [n for n in nodes if n['condition'] == ('if', '$(estimator) and not $(composed)')]
    assert [n['executable'] for n in estimator] == [startup.ESTIMATOR]
    for name, node in {**separate, startup.ESTIMATOR: estimator[0]}.items():
        assert node['name'] == name
        assert node['parameters'] == [params, startup.clock_parameters('$(lockstep)')[name]]
    composed = {n['condition'][1]: n for n in nodes
                if n['executable'] == startup.COMPOSED_EXECUTABLE}
    assert {c: n['arguments'] for c, n in composed.items()} == {
        '$(composed) and not $(estimator)': [], '$(composed) and $(estimator)': ['--estimator']}
    for node in composed.values():
        assert node['condition'][0] == 'if'
        assert node['parameters'] == [params, {'lockstep': '$(lockstep)',
                                               'use_sim_time': '$(lockstep)'}]
