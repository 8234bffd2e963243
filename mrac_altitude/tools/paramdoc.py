"""
The parameter reference of every node, generated from the nodes' ParameterDescriptors.

    python -m mrac_altitude.tools.paramdoc > docs/PARAMETERS.md

Creates each node once (no spinning, no scenario flown) and writes one table per
node: name, default, the descriptor's description, then read-only and the
range.  test/test_readme.py checks that docs/PARAMETERS.md is this output.
"""

import os
from pathlib import Path
import sys
import tempfile
from typing import Dict, List, Optional

BUILTIN = ('use_sim_time', 'start_type_description_service')
"""rclpy's own parameters, left out of the tables."""

HEADER = """\
# Parameters of the nodes

Generated from the nodes' parameter descriptors by
`python -m mrac_altitude.tools.paramdoc > docs/PARAMETERS.md`; do not edit by hand
(`test/test_readme.py` checks that this page is what the command prints).  All SI,
REP-103 ENU.  "read-only" parameters are taken at start-up only (`-p` or a
parameter file); the others can be set live (`ros2 param set`), where the node's
on-set callback checks them and refuses a bad value with the reason.  Ranges are
inclusive.  The shipped values are in `config/mrac_altitude.yaml`.
"""


def _number(value) -> str:
    """Return a range end as the tables write it (1e9, not 1e+09)."""
    if isinstance(value, int) or (value.is_integer() and abs(value) < 1e7):
        return str(int(value))
    text = f'{value:g}'
    return text.replace('e+0', 'e').replace('e+', 'e').replace('e-0', 'e-')


def _default(name: str, value, shipped: Dict[str, str]) -> str:
    """Return a default as a table cell (machine-dependent ones by what they mean)."""
    if name in shipped:
        return shipped[name]
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return '`[' + ', '.join(value) + ']`'
    return f'`{value!r}`'


def _row(name: str, value, descriptor, shipped: Dict[str, str]) -> str:
    """Return one table row of a parameter."""
    notes: List[str] = ['read-only'] if descriptor.read_only else []
    for span in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        notes.append(f'{_number(span.from_value)}..{_number(span.to_value)}')
    text = descriptor.description.replace('|', '\\|')
    if notes:
        text += f' ({", ".join(notes)})'
    return f'| `{name}` | {_default(name, value, shipped)} | {text} |'


def node_table(node, shipped: Optional[Dict[str, str]] = None) -> str:
    """Return the Markdown table of one node's declared parameters (sorted by name)."""
    names = sorted(n for n in node._parameters if n not in BUILTIN)
    descriptors = node.describe_parameters(names)
    rows = [_row(name, node.get_parameter(name).value, d, shipped or {})
            for name, d in zip(names, descriptors)]
    return '\n'.join(['| parameter | default | description |', '|---|---|---|'] + rows)


def parameter_page(domain_id: Optional[int] = None) -> str:
    """Create every node once (on ``domain_id``, default $ROS_DOMAIN_ID); return the page."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from ..nodes.augmenter import AugmenterNode
    from ..nodes.baseline import BaselineNode
    from ..nodes.estimator import EstimatorNode
    from ..nodes.plant import PlantNode
    from ..nodes.recorder import RecorderNode
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    sections = [HEADER]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            made = [(PlantNode, [], {'scenario': 'shipped `config/scenarios/thesis.yaml`'}),
                    (BaselineNode, [], {}), (AugmenterNode, [], {}), (EstimatorNode, [], {}),
                    (RecorderNode, [Parameter('output', value=str(Path(tmp) / 'bag'))],
                     {'output': '`rosbag2_<date-time>`'})]
            for cls, overrides, shipped in made:
                node = cls(parameter_overrides=overrides, context=context)
                try:
                    sections.append(f'## `{node.get_name()}`\n\n{node_table(node, shipped)}\n')
                finally:
                    node.destroy_node()
                    close = getattr(node, 'close', None)
                    if callable(close):
                        close()
    finally:
        context.try_shutdown()
    return '\n'.join(sections)


def main() -> int:
    """Print the page on stdout."""
    sys.stdout.write(parameter_page())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
