"""
Bad input to the command-line tools: one clear line, exit code 2 (1: could not write).

One test per class of bad input per tool (simulate, analyze, demo), each checking
the exit code and the message, and that nothing is destroyed.
"""

import os
from pathlib import Path

from mrac_altitude.io import outputs
from mrac_altitude.io.csvlog import read_csv
from mrac_altitude.tools import analyze, demo, simulate
import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from test_bag_io import flight_records, make_csv, TS

SCENARIO = """\
duration: {duration}
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51]]
disturbance: [[0.0, 0.0], [0.01, 0.0], [0.01, -50.0]]
"""


def scenario(tmp_path: Path, duration='0.2', name='s.yaml') -> Path:
    path = tmp_path / name
    path.write_text(SCENARIO.format(duration=duration))
    return path


def run(main, args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    assert 'Traceback' not in out.err
    return code, out.err


# --- simulate ------------------------------------------------------------------
def test_simulate_refuses_a_scenario_that_is_not_utf8(tmp_path, capsys):
    bad = tmp_path / 'latin1.yaml'
    bad.write_bytes(SCENARIO.format(duration='1.0').encode() + b'# \xe9t\xe9\n')
    code, err = run(simulate.main, [bad, '--csv', tmp_path / 'o.csv'], capsys)
    assert code == 2 and 'not UTF-8' in err and str(bad) in err
    assert not (tmp_path / 'o.csv').exists()


def test_simulate_refuses_absurd_sizes_saying_how_many_samples(tmp_path, capsys):
    code, err = run(simulate.main, [scenario(tmp_path, '1.0e+8'), '--csv', tmp_path / 'o.csv'],
                    capsys)
    assert code == 2 and '25000000001 samples' in err and 'at most' in err


@pytest.mark.parametrize('target', ['dir', 'under_file', 'existing'])
def test_simulate_refuses_unusable_output_paths_before_running(tmp_path, capsys, target):
    (tmp_path / 'dir').mkdir()
    (tmp_path / 'file').write_text('mine')
    (tmp_path / 'existing.csv').write_text('precious')
    path = {'dir': tmp_path / 'dir', 'under_file': tmp_path / 'file' / 'o.csv',
            'existing': tmp_path / 'existing.csv'}[target]
    for option in ('--csv', '--plot'):
        args = [scenario(tmp_path), '--csv', tmp_path / 'ok.csv', option, path]
        code, err = run(simulate.main, args, capsys)
        assert code == 2 and str(path) in err, err
        assert {'dir': 'is a directory', 'under_file': 'not a directory',
                'existing': 'refusing to overwrite'}[target] in err
    assert (tmp_path / 'existing.csv').read_text() == 'precious'
    assert not (tmp_path / 'ok.csv').exists()


def test_simulate_overwrites_only_with_force(tmp_path, capsys):
    out = tmp_path / 'o.csv'
    assert run(simulate.main, [scenario(tmp_path), '--csv', out], capsys)[0] == 0
    assert run(simulate.main, [scenario(tmp_path), '--csv', out], capsys)[0] == 2
    assert run(simulate.main, [scenario(tmp_path), '--csv', out, '--force'], capsys)[0] == 0


@pytest.mark.skipif(os.geteuid() == 0, reason='root can write anywhere')
def test_simulate_refuses_an_unwritable_directory(tmp_path, capsys):
    locked = tmp_path / 'locked'
    locked.mkdir(mode=0o500)
    code, err = run(simulate.main, [scenario(tmp_path), '--csv', locked / 'o.csv'], capsys)
    assert code == 2 and 'not writable' in err


def test_simulate_one_sample_run_reports_na(tmp_path, capsys):
    out = tmp_path / 'one.csv'
    code = simulate.main([str(scenario(tmp_path, '0.001')), '--csv', str(out),
                          '--plot', str(tmp_path / 'one.png')])
    assert code == 0 and len(read_csv(out)['t']) == 1
    code, err = run(analyze.main, [out, '--out', tmp_path / 'a'], capsys)
    assert code == 0
    report = (tmp_path / 'a' / 'report.md').read_text()
    assert 'rise time 10-90 % (s) | n/a |' in report


# --- analyze -------------------------------------------------------------------
def _edit_csv(tmp_path: Path, name: str, edit) -> Path:
    lines = make_csv(tmp_path).read_text().splitlines()
    edit(lines)
    path = tmp_path / name
    path.write_text('\n'.join(lines) + '\n')
    return path


def test_analyze_refuses_a_csv_with_nan_rows(tmp_path, capsys):
    def nan_row(lines):
        lines[5] = ','.join(['nan'] * len(lines[5].split(',')))
    path = _edit_csv(tmp_path, 'nan.csv', nan_row)
    code, err = run(analyze.main, [path, '--out', tmp_path / 'o'], capsys)
    assert code == 2 and 'row 6 has a non-finite t' in err
    assert not (tmp_path / 'o').exists()


def test_analyze_refuses_duplicate_column_names(tmp_path, capsys):
    def duplicate(lines):
        lines[0] = lines[0].replace('w_1', 'altitude')
    path = _edit_csv(tmp_path, 'dup.csv', duplicate)
    code, err = run(analyze.main, [path, '--out', tmp_path / 'o'], capsys)
    assert code == 2 and 'altitude appear more than once' in err


def test_analyze_refuses_a_csv_that_is_not_utf8(tmp_path, capsys):
    path = tmp_path / 'bin.csv'
    path.write_bytes(b't,altitude\n\xff\xfe\n')
    code, err = run(analyze.main, [path, '--out', tmp_path / 'o'], capsys)
    assert code == 2 and str(path) in err


def test_analyze_refuses_duplicate_labels(tmp_path, capsys):
    csv = make_csv(tmp_path)
    for args in ([csv, csv, '--labels', 'same', 'same'], [csv, csv]):
        code, err = run(analyze.main, args + ['--out', tmp_path / 'o'], capsys)
        if '--labels' in args:
            assert code == 2 and 'same given to more than one input' in err
        else:
            assert code == 0      # default labels are made distinct: both flights kept
            assert len(analyze_columns(tmp_path / 'o')) == 2


def analyze_columns(out: Path) -> list:
    import json
    return json.loads((out / 'metrics.json').read_text())['flights']


def test_analyze_refuses_an_out_dir_holding_foreign_files(tmp_path, capsys):
    csv = make_csv(tmp_path)
    (tmp_path / 'mine').mkdir()
    (tmp_path / 'mine' / 'notes.txt').write_text('precious')
    code, err = run(analyze.main, [csv, '--out', tmp_path / 'mine'], capsys)
    assert code == 2 and 'notes.txt' in err and 'did not write' in err
    assert (tmp_path / 'mine' / 'notes.txt').read_text() == 'precious'
    code, err = run(analyze.main, [csv, '--out', csv], capsys)
    assert code == 2 and 'not a directory' in err
    # Its own earlier output is replaced.
    for _ in range(2):
        assert run(analyze.main, [csv, '--out', tmp_path / 'again'], capsys)[0] == 0


def test_analyze_survives_a_bag_with_empty_weights(tmp_path, capsys):
    cols = read_csv(make_csv(tmp_path))
    records = flight_records(cols)
    empty = TS.types['std_msgs/msg/Float64MultiArray'](
        layout=TS.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=np.zeros(0))
    records += [(r[0] + 5, '/augmenter/weights', empty) for r in records if r[1] == '/state']
    bag = tmp_path / 'bag'
    writer = Writer(bag, version=9)
    writer.open()
    conns = {}
    try:
        for t_ns, topic, msg in sorted(records, key=lambda r: r[0]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=TS)
            writer.write(conns[topic], t_ns, TS.serialize_cdr(msg, msg.__msgtype__))
    finally:
        writer.close()
    code, err = run(analyze.main, [bag, '--out', tmp_path / 'o'], capsys)
    assert code == 0, err


# --- demo ----------------------------------------------------------------------
def test_demo_checks_everything_before_touching_the_output(tmp_path, capsys):
    out = tmp_path / 'existing'
    out.mkdir()
    (out / 'thesis.txt').write_text('precious')
    code, err = run(demo.main, ['--out', out, '--scenario', tmp_path / 'nonexistent.yaml'],
                    capsys)
    assert code == 2 and 'cannot be read' in err
    code, err = run(demo.main, ['--out', out], capsys)
    assert code == 2 and 'thesis.txt' in err and 'did not write' in err
    assert (out / 'thesis.txt').read_text() == 'precious'
    bad = tmp_path / 'bad.yaml'
    bad.write_bytes(b'\xff\xfe')
    code, err = run(demo.main, ['--out', tmp_path / 'new', '--scenario', bad], capsys)
    assert code == 2 and 'not UTF-8' in err and not (tmp_path / 'new').exists()


# --- the shared rule -----------------------------------------------------------
def test_output_dir_rule_replaces_only_its_own_entries(tmp_path):
    d = tmp_path / 'out'
    outputs.open_output_dir(d)
    bag, = outputs.claim(d, 'bag')
    bag.mkdir()
    (bag / 'x').write_text('1')
    outputs.check_output_dir(d)
    outputs.open_output_dir(d, clean=True)
    assert not bag.exists() and (d / outputs.MARKER).exists()
    (d / 'user.txt').write_text('u')
    with pytest.raises(outputs.OutputError, match='user.txt'):
        outputs.check_output_dir(d)
    with pytest.raises(outputs.OutputError, match='plain entry'):
        outputs.claim(d, '../escape')
