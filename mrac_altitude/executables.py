"""
The package's executables: one table, read by ``python -m mrac_altitude`` and setup.py.

    python -m mrac_altitude NAME [ARGS ...]      # the same as: ros2 run mrac_altitude NAME

The names are those of ``ros2 run``; setup.py makes a console script of each
entry (installed under lib/mrac_altitude, where ``ros2 run`` and ``ros2
launch`` look).  Adding an executable is one line here.  This module imports
nothing of the package, so setup.py can read it without rclpy.
"""

import importlib
import sys
from typing import Dict, List, Optional

EXECUTABLES: Dict[str, str] = {
    'simulate': 'mrac_altitude.tools.simulate:main',
    'plant': 'mrac_altitude.nodes.plant:main',
    'baseline': 'mrac_altitude.nodes.baseline:main',
    'augmenter': 'mrac_altitude.nodes.augmenter:main',
    'recorder': 'mrac_altitude.nodes.recorder:main',
    'estimator': 'mrac_altitude.nodes.estimator:main',
    'loop': 'mrac_altitude.nodes.loop:main',
    'analyze': 'mrac_altitude.tools.analyze:main',
    'bringup': 'mrac_altitude.tools.bringup:main',
    'demo': 'mrac_altitude.tools.demo:main',
    'campaign': 'mrac_altitude.tools.campaign:main',
    'recover': 'mrac_altitude.tools.recover:main',
    'replay': 'mrac_altitude.tools.replay:main',
    'design': 'mrac_altitude.tools.design:main',
}
"""Executable name -> 'module:function' of its entry point (the function reads sys.argv)."""

EXIT_UNKNOWN = 2
"""Exit code of ``python -m mrac_altitude`` without a known executable name."""


def console_scripts() -> List[str]:
    """Return setup.py's ``console_scripts`` entries, one per executable."""
    return [f'{name} = {target}' for name, target in EXECUTABLES.items()]


def usage() -> str:
    """Return the one-line usage naming every executable."""
    return f"usage: python -m mrac_altitude {{{','.join(EXECUTABLES)}}} [ARGS ...]"


def main(argv: Optional[List[str]] = None) -> int:
    """
    Run the executable named by ``argv[1]`` with the rest of the command line.

    ``argv`` defaults to sys.argv; the executable sees ``[NAME, ARGS ...]`` as
    sys.argv, exactly as its console script would.  Returns its exit code; an
    unknown or missing name prints the usage line on stderr and gives 2.
    """
    argv = list(sys.argv if argv is None else argv)
    name = argv[1] if len(argv) > 1 else ''
    if name in ('-h', '--help'):
        print(usage())
        return 0
    if name not in EXECUTABLES:
        what = f'unknown executable {name!r}' if name else 'no executable named'
        print(f'mrac_altitude: {what}; {usage()}', file=sys.stderr)
        return EXIT_UNKNOWN
    module, function = EXECUTABLES[name].split(':')
    sys.argv[:] = [name] + argv[2:]
    code = getattr(importlib.import_module(module), function)()
    return code if isinstance(code, int) else 0
