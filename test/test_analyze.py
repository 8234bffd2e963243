"""The analyser command: CSVs and bags in, metrics table, JSON, report and figures out."""

import json
from pathlib import Path

import control
from mrac_altitude.io.csvlog import read_csv
from mrac_altitude.tools.analyze import main
import numpy as np
import pytest
from test_bag_io import make_csv, REAL, write_bag, write_flight_bag

FIGURES = ('fig_altitude.png', 'fig_thrust.png', 'fig_speed_disturbance.png',
           'fig_estimation_error.png', 'overview.png')


def _check_outputs(out: Path) -> dict:
    for name in FIGURES:
        assert (out / name).stat().st_size > 10000, name
    report = (out / 'report.md').read_text()
    for name in FIGURES:
        assert f']({name})' in report
    assert '| metric |' in report and 'peak deviation (mm)' in report
    return json.loads((out / 'metrics.json').read_text())


def expected_metrics(cols: dict, t_disturbance: float) -> dict:
    """Compute the metrics of a one-segment flight here, with numpy and python-control."""
    t, alt, sp = cols['t'], cols['altitude'], cols['setpoint']
    after = t >= t_disturbance
    dev = np.abs(alt - sp)[after]
    outside = np.nonzero(dev > 0.02)[0]
    first = t <= t_disturbance        # the initial 0 -> 1 m step, up to the next event
    info = control.step_info(alt[first], T=t[first], yfinal=sp[0], SettlingTimeThreshold=0.02)
    return {
        'peak_deviation': float(dev.max()),
        'recovery_time': (float(t[after][outside[-1] + 1] - t_disturbance) if outside.size
                          else 0.0),                  # 0: never left the 2 cm band
        'rise_time': info['RiseTime'], 'settling_time': info['SettlingTime'],
        'overshoot_pct': info['Overshoot'],
        'rms_error_setpoint': float(np.sqrt(np.mean((alt - sp) ** 2))),
        'rms_error_reference': float(np.sqrt(np.mean((alt - cols['ref_altitude']) ** 2))),
        'rms_thrust_adaptive': float(np.sqrt(np.mean(cols['thrust_adaptive'] ** 2))),
        'peak_thrust_adaptive': float(np.max(np.abs(cols['thrust_adaptive']))),
        'final_matched_uncertainty_estimate': float(cols['disturbance_estimate'][-1]),
        'final_matched_uncertainty_true': float(cols['true_matched_uncertainty'][-1]),
    }


def test_csvs_give_independently_computed_metrics_side_by_side(tmp_path, capsys):
    on, off = make_csv(tmp_path, 'on'), make_csv(tmp_path, 'off')
    capsys.readouterr()
    out = tmp_path / 'report'
    assert main([str(on), str(off), '--out', str(out), '--labels', 'MRAC', 'baseline']) == 0
    stdout = capsys.readouterr().out
    assert 'MRAC #0 (on)' in stdout and 'baseline #0 (off)' in stdout
    doc = _check_outputs(out)
    assert [f['label'] for f in doc['flights']] == ['MRAC', 'baseline']
    for flight, csv in zip(doc['flights'], (on, off)):
        (segment,) = flight['segments']
        (step,) = segment['setpoint_steps']
        (dist,) = segment['disturbance_steps']
        assert dist['t_step'] == pytest.approx(2.5)
        want = expected_metrics(read_csv(csv), 2.5)
        got = {**segment, **step, **dist}
        for key, value in want.items():
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    peak_on, peak_off = (f['segments'][0]['disturbance_steps'][0]['peak_deviation']
                         for f in doc['flights'])
    assert peak_on < 0.5 * peak_off          # adaptation rejects the 50 N step
    assert f'{1000 * peak_on:.2f}' in stdout and f'{1000 * peak_off:.2f}' in stdout


def test_bag_gives_the_same_metrics_as_its_csv(tmp_path, capsys):
    csv = make_csv(tmp_path, 'on')
    cols = read_csv(csv)
    bag = write_flight_bag(tmp_path / 'flight', cols, storage='sqlite3')
    capsys.readouterr()
    out = tmp_path / 'report'
    assert main([str(bag), str(csv), '--out', str(out)]) == 0
    captured = capsys.readouterr()
    # long bag: a progress line every 10 %
    assert [f'{p} %' in captured.err for p in range(10, 101, 10)] == [True] * 10
    doc = _check_outputs(out)
    assert doc['inputs'][0]['kind'] == 'bag' and doc['inputs'][1]['kind'] == 'csv'
    from_bag, from_csv = (f['segments'][0] for f in doc['flights'])
    assert from_bag['disturbance_steps'][0]['peak_deviation'] == pytest.approx(
        from_csv['disturbance_steps'][0]['peak_deviation'], rel=1e-9)
    assert from_bag['rms_error_reference'] == pytest.approx(
        from_csv['rms_error_reference'], rel=1e-9)
    assert from_bag['final_matched_uncertainty_true'] == pytest.approx(
        from_csv['final_matched_uncertainty_true'], rel=1e-6)


def test_disturbance_times_override(tmp_path, capsys):
    csv = make_csv(tmp_path, 'on')
    out = tmp_path / 'r'
    assert main([str(csv), '--out', str(out), '--disturbance-times', '1.0', '2.5']) == 0
    steps = json.loads((out / 'metrics.json').read_text())['flights'][0]['segments'][0][
        'disturbance_steps']
    assert [s['t_step'] for s in steps] == [1.0, 2.5]


def test_unusable_inputs_exit_2_with_a_message(tmp_path, capsys):
    assert main([str(tmp_path / 'nothing'), '--out', str(tmp_path / 'o')]) == 2
    assert 'no such file' in capsys.readouterr().err
    bag = write_bag(tmp_path / 'nosetpoint', [])  # empty bag
    assert main([str(bag), '--out', str(tmp_path / 'o')]) == 2
    assert 'no state topic' in capsys.readouterr().err
    csv = make_csv(tmp_path, 'on')
    capsys.readouterr()
    assert main([str(csv), '--labels', 'a', 'b', '--out', str(tmp_path / 'o')]) == 2
    assert 'labels' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


@pytest.mark.skipif(not REAL, reason='../shared/realbags not present')
@pytest.mark.parametrize('bag', REAL, ids=[p.name for p in REAL])
def test_real_bags_exit_2_listing_their_topics(bag, tmp_path, capsys):
    from mrac_altitude.io.bags import summarise
    assert main([str(bag), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'Traceback' not in err and 'no state topic' in err
    for topic, info in summarise(bag).topics.items():
        assert topic in err and info.msgtype in err
    assert not (tmp_path / 'o').exists()
