"""nodes/main.py: executor choice, exit codes, and what run() swallows (only the shutdown race)."""

import os

from mrac_altitude.nodes import main
import pytest
import rclpy
from rclpy.node import Node
from ros_harness import new_domain

pytestmark = pytest.mark.dds


@pytest.fixture(autouse=True)
def isolated(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(new_domain()))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv(main.EXECUTOR_ENV, raising=False)


def test_executor_option_is_taken_out_of_the_command_line(monkeypatch):
    assert main.split_executor_option(['x', '--executor', 'single', '--ros-args', '-p',
                                       'a:=1']) == ('single', ['x', '--ros-args', '-p', 'a:=1'])
    assert main.split_executor_option(['x', '--executor=single']) == ('single', ['x'])
    assert main.split_executor_option(['x']) == ('events', ['x'])
    # After --ros-args it is not ours.
    assert main.split_executor_option(['x', '--ros-args', '--executor', 'single'])[0] == \
        'events'
    monkeypatch.setenv(main.EXECUTOR_ENV, 'single')
    assert main.split_executor_option(['x'])[0] == 'single'


class Ticker(Node):
    """Count timer calls; finish() or fail after a few."""

    def __init__(self, then: str) -> None:
        super().__init__('ticker')
        self.calls = 0
        self.then = then
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.calls += 1
        if self.calls == 5:
            if self.then == 'finish':
                main.finish(self, 7)
            elif self.then == 'bug':
                raise ZeroDivisionError('a bug in a callback')
            elif self.then == 'exit':
                raise SystemExit(4)


@pytest.mark.parametrize('executor', main.EXECUTORS)
@pytest.mark.parametrize('then, code', [('finish', 7), ('exit', 4), ('bug', 1)])
def test_run_spins_timers_and_returns_the_code(executor, then, code, capfd):
    made = []
    assert main.run(lambda: made.append(Ticker(then)) or made[-1],
                    ['t', '--executor', executor]) == code
    assert made[0].calls >= 5             # the executor really ran the timer (no stall)
    err = capfd.readouterr().err
    assert ('a bug in a callback' in err) == (then == 'bug')


def test_start_error_gives_its_code_and_one_line(capfd):
    def refuse():
        raise main.NodeStartError('cannot start: reason', main.EXIT_BAD_INPUT)
    assert main.run(refuse, ['t'], 'refuser') == 2
    err = capfd.readouterr().err
    assert 'cannot start: reason' in err and 'Traceback' not in err
    assert not rclpy.ok()


def test_unknown_executor_is_bad_input(capfd):
    assert main.run(lambda: Ticker('finish'), ['t', '--executor', 'fast']) == 2
    assert 'events, single' in capfd.readouterr().err


def test_composed_run_spins_every_node_on_one_executor():
    nodes = []

    def make():
        nodes.extend([Ticker('none'), Node('second')])
        nodes[1].hits = 0
        nodes[1].create_timer(0.01, lambda: setattr(nodes[1], 'hits', nodes[1].hits + 1)
                              or (nodes[1].hits == 20 and main.finish(nodes[1], 0)))
        return nodes
    assert main.run(make, ['t']) == 0
    assert nodes[0].calls >= 10 and nodes[1].hits >= 20
    assert os.environ.get(main.EXECUTOR_ENV) is None
