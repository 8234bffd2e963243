"""package.xml declares every third-party import, and every key resolves with stock rosdep."""

import ast
from pathlib import Path
import sys
from typing import Dict, Iterable, Set
import xml.etree.ElementTree as ET

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'mrac_altitude'

ROS_PACKAGES = {
    # rosdep resolves a ROS package by its name through the rosdistro's
    # distribution file; each of these was confirmed as a released package in
    # ros/rosdistro jazzy/distribution.yaml (commit 8468e88c) under the repository named.
    'ament_flake8',             # ament_lint
    'ament_index_python',       # ament_index
    'ament_pep257',             # ament_lint
    'builtin_interfaces',       # rcl_interfaces
    'diagnostic_msgs',          # common_interfaces
    'geometry_msgs',            # common_interfaces
    'launch',                   # launch
    'launch_ros',               # launch_ros
    'nav_msgs',                 # common_interfaces
    'sensor_msgs',              # common_interfaces
    'rcl_interfaces',           # rcl_interfaces
    'rclpy',                    # rclpy
    'rosgraph_msgs',            # rcl_interfaces
    'std_msgs',                 # common_interfaces
}
"""ROS packages the package uses: Python module name = rosdep key = package name."""

SYSTEM_KEYS = {
    # Python module -> rosdep key.  Every key was confirmed as a top-level key of
    # ros/rosdistro rosdep/python.yaml (commit 8468e88c, no network needed here).
    'control': 'python-control-pip',       # pip: control (python-control)
    'distributed': 'python3-dask-distributed-pip',   # shipped: rosdep/mrac_altitude.yaml
    'hypothesis': 'python3-hypothesis',
    'matplotlib': 'python3-matplotlib',
    'numpy': 'python3-numpy',
    'pytest': 'python3-pytest',
    'pyulog': 'python3-pyulog-pip',        # shipped: rosdep/mrac_altitude.yaml
    'rosbags': 'python3-rosbags-pip',      # pip: rosbags; added in ros/rosdistro#37795
    'rotorpy': 'python3-rotorpy-pip',      # shipped: rosdep/mrac_altitude.yaml
    'scipy': 'python3-scipy',
    'tqdm': 'python3-tqdm',                # added in ros/rosdistro#24725
    'yaml': 'python3-yaml',
}
"""Third-party Python modules outside ROS and their rosdep keys."""

SHIPPED_KEYS_FILE = ROOT / 'rosdep' / 'mrac_altitude.yaml'
"""The rosdep source shipped with the package for keys rosdistro lacks (README: how to add)."""


def shipped_keys() -> Set[str]:
    """Return the keys the shipped rosdep file defines, each with a rule per platform."""
    import yaml
    rules = yaml.safe_load(SHIPPED_KEYS_FILE.read_text())
    for key, platforms in rules.items():
        assert {'debian', 'ubuntu'} <= set(platforms), f'{key}: needs debian and ubuntu rules'
    return set(rules)


SHIPPED = {'python3-dask-distributed-pip', 'python3-pyulog-pip', 'python3-rotorpy-pip'}
"""Keys absent from ros/rosdistro rosdep/python.yaml (checked at its commit 662921b9)."""

STANDARD_KEYS = ROS_PACKAGES | set(SYSTEM_KEYS.values()) - SHIPPED


def rosdep_key(module: str) -> str:
    """Return the rosdep key that provides a top-level Python module."""
    if module in ROS_PACKAGES:
        return module
    if module in SYSTEM_KEYS:
        return SYSTEM_KEYS[module]
    raise AssertionError(f'no rosdep key known for the module {module!r}: add it to '
                         'SYSTEM_KEYS or ROS_PACKAGES (confirmed in rosdistro) and to '
                         'package.xml')


def dependencies(*tags: str) -> Set[str]:
    """Return the package.xml keys under the given tags."""
    tree = ET.parse(ROOT / 'package.xml')
    return {e.text.strip() for tag in tags for e in tree.getroot().iter(tag)}


def third_party_imports(files: Iterable[Path], local: Set[str] = frozenset()) -> Dict[str, Set]:
    """Top-level modules imported by ``files`` that are neither stdlib nor ours."""
    found: Dict[str, Set[str]] = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != PACKAGE and top not in local:
                    found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def package_files():
    """Return the installed Python code: the package and the launch files."""
    return sorted((ROOT / PACKAGE).rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))


def test_every_import_of_the_package_is_an_exec_depend():
    imports = third_party_imports(package_files())
    assert {'numpy', 'rclpy', 'launch', 'launch_ros', 'ament_index_python'} <= set(imports)
    declared = dependencies('exec_depend', 'depend')
    missing = {m: sorted(files) for m, files in imports.items()
               if rosdep_key(m) not in declared}
    assert not missing, f'package.xml lacks exec_depend for: {missing}'


def test_every_exec_depend_is_imported():
    used = {rosdep_key(m) for m in third_party_imports(package_files())}
    unused = dependencies('exec_depend') - used
    assert not unused, f'exec_depend not imported by the package: {sorted(unused)}'


def test_every_import_of_the_tests_is_a_dependency():
    tests = sorted((ROOT / 'test').rglob('*.py'))
    local = {p.stem for p in tests}           # ros_harness, test_bag_io, ...
    imports = third_party_imports(tests, local)
    assert 'pytest' in imports
    declared = dependencies('exec_depend', 'depend', 'test_depend')
    missing = {m: sorted(files) for m, files in imports.items()
               if rosdep_key(m) not in declared}
    assert not missing, f'package.xml lacks test_depend for: {missing}'


def test_every_key_is_a_standard_rosdep_key():
    keys = dependencies('depend', 'build_depend', 'buildtool_depend', 'exec_depend',
                        'test_depend', 'build_export_depend', 'doc_depend')
    assert 'python3-rosbags-pip' in keys
    unknown = keys - STANDARD_KEYS - shipped_keys()
    assert not unknown, (f'keys neither confirmed in rosdistro nor defined by '
                         f'{SHIPPED_KEYS_FILE.name}: {sorted(unknown)}')


def test_the_shipped_rosdep_file_defines_only_keys_rosdistro_lacks():
    assert shipped_keys() == SHIPPED
    assert not shipped_keys() & STANDARD_KEYS
