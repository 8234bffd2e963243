"""The ``design`` command: vehicle spec -> parameters, scenario, report (exit 2 on bad input)."""

from pathlib import Path

from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.yamlload import read_yaml
from mrac_altitude.tools.design import main
import pytest

THESIS_SPEC = """nominal_mass: 1.51
mass_range: [1.057, 3.02]
thrust_range: [0.0, 1000.0]
max_disturbance: 60.0
rate_hz: 250.0
"""


def _spec(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'vehicle.yaml'
    path.write_text(text)
    return path


def test_design_writes_parameters_scenario_and_report(tmp_path, capsys):
    out = tmp_path / 'out'
    assert main([str(_spec(tmp_path, THESIS_SPEC)), '--out', str(out)]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith('.')) == [
        'params.yaml', 'report.txt', 'scenario.yaml']
    params = read_yaml(out / 'params.yaml')
    augmenter = params['/**/augmenter']['ros__parameters']
    assert augmenter['k1'] == [60.4, 21.14] and augmenter['reference_model'] == 'thesis'
    assert params['/**/baseline']['ros__parameters']['poles'] == [-5.0, -10.0, -20.0]
    assert params['/**/plant']['ros__parameters']['scenario'] == str(
        (out / 'scenario.yaml').resolve())
    scenario = load_scenario(out / 'scenario.yaml')
    assert scenario.models.design().nominal_mass == 1.51
    assert 'delay margin' in (out / 'report.txt').read_text()
    assert 'choices:' in capsys.readouterr().out
    # An earlier output is never replaced.
    assert main([str(_spec(tmp_path, THESIS_SPEC)), '--out', str(out)]) == 2
    assert 'never replaced' in capsys.readouterr().err


@pytest.mark.parametrize('change, key', [
    ('mass_range: [1.6, 3.0]', 'mass_range'),
    ('thrust_range: [0.0, 10.0]', 'thrust_range'),
    ('rate_hz: 10.0', 'rate_hz'),
    ('nominal_mass: .nan', 'nominal_mass'),
    ('max_disturbance: .inf', 'max_disturbance'),
    ('colour: red', 'colour'),
])
def test_bad_spec_is_one_line_naming_the_key_and_writes_nothing(tmp_path, capsys, change, key):
    lines = [line for line in THESIS_SPEC.splitlines()
             if not line.startswith(change.split(':')[0] + ':')]
    out = tmp_path / 'out'
    assert main([str(_spec(tmp_path, '\n'.join(lines + [change]) + '\n')), '--out',
                 str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f': {key}' in err, err
    assert not out.exists()
    assert not any(p.name.startswith('.out') for p in tmp_path.iterdir())
