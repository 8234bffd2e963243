"""The core's curated public API: every name resolves, lazily, to its module's object."""

from importlib import import_module
import subprocess
import sys

import mrac_altitude.core as core
import pytest


def test_every_exported_name_is_its_modules_object():
    assert 'make_design' in core.__all__ and 'simulate' in core.__all__
    for name in core.__all__:
        module = import_module(f'mrac_altitude.core.{core._MODULE_OF[name]}')
        assert getattr(core, name) is getattr(module, name), name


def test_star_import_gives_exactly_the_curated_names():
    namespace = {}
    exec('from mrac_altitude.core import *', namespace)
    assert sorted(k for k in namespace if k != '__builtins__') == core.__all__
    assert set(core.__all__) <= set(dir(core))


def test_unknown_names_raise_attribute_error():
    with pytest.raises(AttributeError, match='no attribute'):
        core.plant_derivative      # noqa: B018 (removed dead code stays gone)


def test_importing_units_does_not_import_the_whole_core():
    # The recorder and ros.messages need only core.units: no scipy for them.
    code = ('import sys, mrac_altitude.core.units; '
            'print(sorted(m for m in ("numpy", "scipy", "yaml") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.strip()
    assert out == '[]'
