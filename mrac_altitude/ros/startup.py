"""
Start-up settings of the loop, in one home: the launch file, bringup and the composed loop.

The nodes of the loop, the shipped parameter file, the launch arguments, the
flags bringup and ``loop`` share, and the parameters each flag sets on which
node (e.g. what the plant waits for before a recorded flight).  Imports
nothing of rclpy, so the launch file, bringup and the tests read it anywhere.
"""

import argparse
from typing import Dict, Tuple

LOOP_NODES: Tuple[str, ...] = ('plant', 'baseline', 'augmenter')
"""Node names of the loop, which are also their executables (``ros2 run`` names)."""
COMPOSED_EXECUTABLE = 'loop'
"""The executable running the three nodes in one process."""
RECORDER = 'recorder'
"""Node name and executable of the recorder."""
ESTIMATOR = 'estimator'
"""Node name and executable of the state estimator (``--estimator``, ``estimator:=true``)."""

PARAMS_FILE: Tuple[str, ...] = ('config', 'mrac_altitude.yaml')
"""The shipped parameter file, relative to the package's share folder (or the source tree)."""

LAUNCH_ARGUMENTS: Dict[str, Tuple[str, str]] = {
    'lockstep': ('false', 'plant publishes /clock and waits for every answer'),
    'namespace': ('', 'namespace of the whole loop'),
    'composed': ('false', 'all nodes in one process (the loop executable)'),
    'estimator': ('false', 'also run the state estimator: it publishes state from the '
                  "plant's sensors (a scenario with a state_filter)"),
}
"""Launch argument -> (default, description); bringup's flags of the same names match."""

STORAGES: Tuple[str, ...] = ('mcap', 'sqlite3')
"""Bag storage plugins of --storage; the first is the default."""
RECORDED_START: Dict[str, object] = {
    'wait_subscribers': 3, 'wait_for_recorder': True, 'start_delay': 0.5,
}
"""
Plant parameters of a recorded flight: the first sample waits for the three readers
of /state (baseline, augmenter, recorder), for the recorder's ready (it matched every
publisher it records), then start_delay (s, wall time) more.
"""

NodeParameters = Dict[str, Dict[str, object]]
"""Node name -> {parameter name: value}."""


def add_flight_options(parser: argparse.ArgumentParser, record_help: str) -> None:
    """Add the flags bringup and the composed loop share (lockstep, scenario, recording)."""
    parser.add_argument('--lockstep', action='store_true',
                        help=LAUNCH_ARGUMENTS['lockstep'][1])
    parser.add_argument('--scenario', help='scenario YAML for the plant (and the estimator)')
    parser.add_argument('--estimator', action='store_true',
                        help=LAUNCH_ARGUMENTS['estimator'][1])
    parser.add_argument('--adaptation', choices=('on', 'off'),
                        help='initial adaptation_enabled of the augmenter')
    parser.add_argument('--record', help=record_help)
    parser.add_argument('--storage', choices=STORAGES, default=STORAGES[0])
    parser.add_argument('--exit-at-end', action='store_true', help='stop with the scenario')


def clock_parameters(lockstep) -> NodeParameters:
    """
    Return the parameters the lockstep choice sets on every node.

    ``lockstep`` is a bool, or a launch substitution passed through as it is:
    the lockstep plant publishes /clock, every other node then uses sim time.
    """
    out: NodeParameters = {name: {'use_sim_time': lockstep}
                           for name in (RECORDER, ESTIMATOR) + LOOP_NODES}
    out['plant'] = {'lockstep': lockstep}
    return out


def flag_parameters(ns: argparse.Namespace) -> NodeParameters:
    """
    Return the parameters the flags of add_flight_options ask for, per node.

    Only what a flag asks for (a flag left out sets nothing: the parameter file
    and ``-p`` decide); the recorder's entry is there only with ``--record``,
    the estimator's (last) with ``--estimator``, which is given the plant's
    ``--scenario`` too.
    """
    out: NodeParameters = clock_parameters(True) if ns.lockstep else {
        name: {} for name in (RECORDER, ESTIMATOR) + LOOP_NODES}
    plant = out['plant']
    if ns.exit_at_end:
        plant['exit_at_end'] = True
    if ns.scenario:
        plant['scenario'] = str(ns.scenario)
        out[ESTIMATOR]['scenario'] = str(ns.scenario)
    if ns.adaptation:
        out['augmenter']['adaptation_enabled'] = ns.adaptation == 'on'
    if ns.record:
        plant.update(RECORDED_START)
        out[RECORDER].update(output=str(ns.record), storage=ns.storage)
    else:
        del out[RECORDER]
    estimator = out.pop(ESTIMATOR)
    if ns.estimator:
        out[ESTIMATOR] = estimator
    return out


def ros_arg(name: str, value: object) -> str:
    """Return ``name:=value`` of a ``-p`` command-line option (bools as true/false)."""
    text = str(value).lower() if isinstance(value, bool) else str(value)
    return f'{name}:={text}'
