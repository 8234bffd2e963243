"""
The whole loop in one process: plant, baseline, augmenter (optionally estimator, recorder).

    ros2 run mrac_altitude loop [--lockstep] [--scenario FILE] [--estimator]
        [--adaptation on|off] [--record BAG [--storage mcap|sqlite3]] [--exit-at-end]
        [--executor events|single]
        [--ros-args --params-file config/mrac_altitude.yaml -r __ns:=/uav1]

The rclpy counterpart of a component container: the same node classes, names,
topics and parameters as the separate executables, spun on one executor in
one process, so a sample's hops never leave the process.  Use it for speed
(lockstep simulation campaigns); use the separate processes (the default of
``ros2 launch`` and ``bringup``) for isolation and on a real vehicle.
"""

import argparse
import sys
from typing import List, Optional

from rclpy.node import Node
from rclpy.parameter import Parameter

from .augmenter import AugmenterNode
from .baseline import BaselineNode
from .main import run, split_executor_option
from .plant import PlantNode
from ..ros.startup import add_flight_options, flag_parameters


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface (before --ros-args)."""
    p = argparse.ArgumentParser(prog='loop', description='The MRAC-OBA loop in one process.')
    add_flight_options(p, 'also record a bag to this (new) folder, in-process')
    return p


def overrides(ns: argparse.Namespace) -> dict:
    """Return the parameter overrides each flag sets, per node (name -> list of Parameter)."""
    # Only what a flag asks for: the rest comes from --ros-args (params file, -p), as
    # for the separate executables (overrides given here would win over those).
    return {name: [Parameter(key, value=value) for key, value in values.items()]
            for name, values in flag_parameters(ns).items()}


def make_nodes(ns: argparse.Namespace) -> List[Node]:
    """Create the loop's nodes (the recorder first, the plant last); none left on failure."""
    classes = {'baseline': BaselineNode, 'augmenter': AugmenterNode, 'plant': PlantNode}
    if ns.record:
        from .recorder import RecorderNode
        classes = {'recorder': RecorderNode, **classes}
    if ns.estimator:
        from .estimator import EstimatorNode
        classes = {name: cls for name, cls in classes.items() if name != 'plant'}
        classes.update(estimator=EstimatorNode, plant=PlantNode)
    params = overrides(ns)
    nodes: List[Node] = []
    try:
        for name, cls in classes.items():
            nodes.append(cls(parameter_overrides=params[name]))
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
            close = getattr(node, 'close', None)
            if callable(close):
                close()
        raise
    return nodes


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude loop`."""
    argv = list(sys.argv if args is None else ['loop'] + list(args))
    executor, argv = split_executor_option(argv)
    end = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    ns = build_parser().parse_args(argv[1:end])
    return run(lambda: make_nodes(ns), [argv[0], '--executor', executor] + argv[end:], 'loop')


if __name__ == '__main__':
    raise SystemExit(main())
