"""The simulator command: CSV contract, switches and exit codes."""

from pathlib import Path

from mrac_altitude.io.csvlog import CSV_COLUMNS
from mrac_altitude.io.csvlog import read_csv
from mrac_altitude.tools.simulate import main
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / 'config' / 'scenarios' / 'thesis.yaml'


def test_csv_has_the_contract_columns_in_order(tmp_path):
    out = tmp_path / 'run.csv'
    assert main([str(THESIS), '--csv', str(out), '--plot', str(tmp_path / 'p.png')]) == 0
    header = out.read_text().splitlines()[0].split(',')
    assert tuple(header[:len(CSV_COLUMNS)]) == CSV_COLUMNS
    cols = read_csv(out)
    assert len(cols['t']) == 5001
    assert cols['t'][1] == 0.004
    # ENU: climbs to +1 m, thrust up is positive, the 50 N push is negative.
    assert abs(cols['altitude'][-1] - 1.0) < 1e-6 and cols['setpoint'][0] == 1.0
    assert cols['thrust_baseline'][0] > 0.0
    assert cols['disturbance'][-1] == -50.0 and cols['mass'][-1] == 1.9
    assert (tmp_path / 'p.png').stat().st_size > 10000


def test_adaptation_off_gives_zero_adaptive_thrust(tmp_path):
    out = tmp_path / 'off.csv'
    assert main([str(THESIS), '--csv', str(out), '--adaptation', 'off']) == 0
    cols = read_csv(out)
    assert np.all(cols['thrust_adaptive'] == 0.0)
    assert np.all(cols['adaptation_enabled'] == 0.0)


def test_bad_scenario_exits_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(THESIS.read_text().replace('duration: 20.0', 'duration: -1.0'))
    assert main([str(bad), '--csv', str(tmp_path / 'x.csv')]) == 2
    assert 'duration' in capsys.readouterr().err
    assert not (tmp_path / 'x.csv').exists()


def test_faults_noise_and_limits_come_from_the_scenario_file(tmp_path):
    faulty = tmp_path / 'faulty.yaml'
    faulty.write_text(THESIS.read_text() + 'thrust_limits: [0.0, 40.0]\n'
                      'faults: {adaptive_delay: 0.004, baseline_delay: 0.004}\n'
                      'noise: {altitude_std: 0.001, seed: 2}\n')
    out = tmp_path / 'f.csv'
    assert main([str(faulty), '--csv', str(out), '--adaptation', 'off']) == 0
    cols = read_csv(out)
    assert np.max(cols['thrust_total']) == 40.0       # the limit bites on the 50 N push
    # One sample late: the total applied is the previous sample's u_b (clipped).
    k = np.flatnonzero(cols['thrust_total'] < 40.0)[5:10]
    np.testing.assert_array_equal(cols['thrust_total'][k], cols['thrust_baseline'][k - 1])


def test_bad_fault_key_exits_2_naming_it(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(THESIS.read_text() + 'faults: {adaptive_drop: 2.0}\n')
    assert main([str(bad), '--csv', str(tmp_path / 'x.csv')]) == 2
    assert 'faults.adaptive_drop' in capsys.readouterr().err
