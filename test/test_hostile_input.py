"""
Hostile but realistic input to campaign, simulate, recover and analyze.

One test per class of input and tool (as test_bad_input.py): each checks the
exit code, that the message is one line without a traceback, and that
nothing of the user's is destroyed or left half-written.  The tools run
in-process (main()); nothing here starts a Dask cluster.
"""

import json
from pathlib import Path
import shutil

from mrac_altitude.core import campaign as core_campaign
from mrac_altitude.core.scenario import load_scenario, ScenarioError
from mrac_altitude.core.yamlload import MAX_DEPTH
from mrac_altitude.io import outputs
from mrac_altitude.io.bag_writer import DurableWriter
from mrac_altitude.tools import analyze, campaign, recover, simulate
import pytest
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores
import yaml

BASE = {'duration': 0.2, 'rate_hz': 100.0, 'setpoint': [[0.0, 1.0]], 'mass': [[0.0, 1.51]],
        'disturbance': [[0.0, 0.0], [0.1, 0.0], [0.1, -20.0]]}
SPEC = {'base': BASE, 'runs': 4, 'seed': 1, 'tolerance': 0.05, 'metrics_start': 0.0,
        'batch_size': 2, 'distributions': {'mass[0][1]': {'uniform': [1.2, 2.0]}}}


TS = get_typestore(Stores.ROS2_JAZZY)


def record(path: Path, storage: str, syncs: int, crash: bool = True) -> Path:
    """Write a bag of ``syncs`` chunks of 50 Float64 messages; closed unless ``crash``."""
    w = DurableWriter(path, storage_plugin={'mcap': StoragePlugin.MCAP,
                                            'sqlite3': StoragePlugin.SQLITE3}[storage])
    w.open()
    conn = w.add_connection('/plant/mass', 'std_msgs/msg/Float64', typestore=TS)
    for k in range(50 * syncs):
        w.write(conn, 1000 + k, TS.serialize_cdr(TS.types['std_msgs/msg/Float64'](data=1.5),
                                                 'std_msgs/msg/Float64'))
        if k % 50 == 49:
            w.sync()
    if crash:
        w._syncer.drain()
        crashed = path.with_name(path.name + '_crashed')
        shutil.copytree(path, crashed)
        w.close()
        return crashed
    w.close()
    return path


def run(main, args, capsys):
    """Run a tool's main(); returns (exit code, stderr), checking for one clean line."""
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert 'Traceback' not in err, err
    if code:
        lines = [line for line in err.splitlines() if 'error' in line]
        assert len(lines) == 1, err
    return code, err


def write(path: Path, data) -> Path:
    """Write YAML (a mapping) or raw bytes/text to path."""
    if isinstance(data, bytes):
        path.write_bytes(data)
    elif isinstance(data, str):
        path.write_text(data)
    else:
        path.write_text(yaml.safe_dump(data))
    return path


def nested(depth: int) -> str:
    """Return a scenario whose noise key nests ``depth`` lists deep."""
    return yaml.safe_dump(BASE) + 'noise: ' + '[' * depth + '1' + ']' * depth + '\n'


# --- campaign: data destroyed ------------------------------------------------------
def test_campaign_leaves_a_directory_of_user_files_untouched(tmp_path, capsys):
    mine = tmp_path / 'mine'
    (mine / 'worst').mkdir(parents=True)
    files = {'summary.md': 'my notes', 'runs.csv': 'a,b\n1,2\n',
             'cdf_peak_deviation.png': 'not a png', 'worst/worst_1_mine.yaml': 'x: 1\n'}
    for name, text in files.items():
        (mine / name).write_text(text)
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', SPEC), '--out', mine,
                                    '--no-progress'], capsys)
    assert code == 2 and 'did not write' in err
    assert {n: (mine / n).read_text() for n in files} == files
    assert sorted(p.name for p in mine.iterdir()) == ['cdf_peak_deviation.png', 'runs.csv',
                                                      'summary.md', 'worst']


@pytest.mark.parametrize('target', ['file', 'under_file'])
def test_campaign_refuses_an_out_that_is_a_file(tmp_path, capsys, target):
    spec = write(tmp_path / 's.yaml', SPEC)
    out = spec if target == 'file' else spec / 'sub'
    code, err = run(campaign.main, [spec, '--out', out, '--no-progress'], capsys)
    assert code == 2 and 'not a directory' in err
    assert yaml.safe_load(spec.read_text()) == SPEC


def ours(tmp_path: Path, spec: dict, name: str = 'out') -> Path:
    """Make a directory as a campaign of ``spec`` leaves it (marker, campaign.json)."""
    parsed = core_campaign.parse_spec(spec)
    out = tmp_path / name
    campaign.open_campaign(out, campaign.check_campaign(parsed, out))
    return out


def test_campaign_resume_refuses_a_changed_spec_saying_what_changed(tmp_path, capsys):
    out = ours(tmp_path, SPEC)
    changed = dict(SPEC, tolerance=0.5, runs=1)
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', changed), '--out', out,
                                    '--no-progress'], capsys)
    assert code == 2 and 'runs: 4 -> 1' in err and 'tolerance: 0.05 -> 0.5' in err
    seed = dict(SPEC, seed=2)
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', seed), '--out', out,
                                    '--no-progress'], capsys)
    assert code == 2 and 'seed: 1 -> 2' in err


def test_campaign_resume_refuses_another_code_version(tmp_path, capsys):
    out = ours(tmp_path, SPEC)
    state = json.loads((out / 'campaign.json').read_text())
    state['code'] = '0123456789abcdef'
    (out / 'campaign.json').write_text(json.dumps(state))
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', SPEC), '--out', out,
                                    '--no-progress'], capsys)
    assert code == 2 and 'code version 0123456789abcdef' in err


@pytest.mark.parametrize('name, content, words', [
    ('campaign.json', b'{not json', 'campaign.json is unreadable'),
    ('campaign.json', b'\xff\xfe\x00\x01', 'campaign.json is unreadable'),
    ('campaign.json', b'[1, 2]', 'campaign.json is unreadable'),
    ('runs.csv', b'\xff\xfe garbage\n', 'runs.csv: not UTF-8'),
    ('runs.csv', b'id,other\n1,2\n', 'runs.csv: its header'),
])
def test_campaign_resume_refuses_a_corrupt_state_file(tmp_path, capsys, name, content, words):
    out = ours(tmp_path, SPEC)
    (out / name).write_bytes(content)
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', SPEC), '--out', out,
                                    '--no-progress'], capsys)
    assert code == 2 and words in err, err
    assert (out / name).read_bytes() == content


# --- campaign: bad specs -----------------------------------------------------------
@pytest.mark.parametrize('content, words', [
    (yaml.safe_dump(SPEC).encode() + b'# caf\xe9\n', 'not UTF-8'),
    (b'\x00\x01\x02binary', 'NUL byte'),
    (b'runs: [1, 2\nseed: 1\n', 'not valid YAML'),
    (b'base: &b {duration: 1.0}\nbase_file: *b\n', 'aliases'),
    (yaml.safe_dump(dict(SPEC, distributions={'baseline': {'choice': [
        [['thesis']], 'cascade']}})).encode(), 'must be a scalar'),
    (yaml.safe_dump(dict(SPEC, seed=2 ** 70)).encode(), 'seed'),
    (yaml.safe_dump(dict(SPEC, batch_size=10 ** 30)).encode(), 'batch_size'),
    (yaml.safe_dump(dict(SPEC, runs=10 ** 8)).encode(), 'runs'),
    (yaml.safe_dump(dict(SPEC, distributions={'mass[0][1]': {
        'uniform': [-1.0e308, 1.0e308]}})).encode(), 'uniform'),
    (yaml.safe_dump(dict(SPEC, tolerance=1e300)).encode(), 'tolerance'),
    (yaml.safe_dump(dict(SPEC, base=dict(BASE, model='nonlinear',
                                         vehicle={'rotor_count': 10 ** 400})))
     .encode(), 'rotor_count'),
    (b'base: ' + b'[' * 5000 + b']' * 5000 + b'\nruns: 1\nseed: 1\n', 'nested deeper'),
    (b'runs: 1e9\nseed: 1\nbase: {}\n', 'base'),
])
def test_campaign_refuses_a_hostile_spec_in_one_line(tmp_path, capsys, content, words):
    out = tmp_path / 'o'
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', content), '--out', out,
                                    '--no-progress'], capsys)
    assert code == 2 and words in err, err
    assert not out.exists()


def test_campaign_reads_a_spec_with_a_bom_and_exponents_without_a_dot(tmp_path):
    text = '\ufeff' + yaml.safe_dump(dict(SPEC, tolerance='XTOLX')).replace('XTOLX', '5e-2')
    spec = core_campaign.load_spec(write(tmp_path / 's.yaml', text.encode('utf-8')))
    assert spec.tolerance == 0.05


def test_campaign_refuses_a_base_file_that_is_not_utf8(tmp_path, capsys):
    (tmp_path / 'base.yaml').write_bytes(yaml.safe_dump(BASE).encode() + b'# \xe9\n')
    spec = {k: v for k, v in SPEC.items() if k != 'base'}
    spec['base_file'] = 'base.yaml'
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', spec), '--out', tmp_path / 'o',
                                    '--no-progress'], capsys)
    assert code == 2 and 'base_file' in err and 'not UTF-8' in err


# --- campaign: bounded, fast failure ---------------------------------------------
@pytest.mark.parametrize('address, code, words', [
    ('tcp://127.0.0.1:1', 1, 'no Dask scheduler there'),
    ('not a url', 2, 'not a scheduler address'),
])
def test_campaign_fails_fast_without_a_scheduler_writing_nothing(tmp_path, capsys, address,
                                                                 code, words):
    out = tmp_path / 'o'
    got, err = run(campaign.main, [write(tmp_path / 's.yaml', SPEC), '--out', out,
                                   '--scheduler', address, '--no-progress'], capsys)
    assert got == code and words in err
    assert '4 draws, 0 already' in err              # the progress line came first
    assert not out.exists() and not list(tmp_path.glob('.o.partial*'))


def test_the_largest_campaign_makes_no_draw_before_its_first_task(tmp_path, capsys,
                                                                  monkeypatch):
    def no_cluster(ns):
        raise campaign.CampaignRunError('stopped here by the test')
    monkeypatch.setattr(campaign, '_make_client', no_cluster)
    spec = dict(SPEC, runs=core_campaign.MAX_RUNS)
    code, err = run(campaign.main, [write(tmp_path / 's.yaml', spec), '--out', tmp_path / 'o',
                                    '--no-progress'], capsys)
    assert code == 1 and f'{core_campaign.MAX_RUNS} draws, 0 already' in err


def test_campaign_figures_survive_a_campaign_where_every_run_diverged(tmp_path):
    spec = core_campaign.parse_spec(dict(SPEC, distributions={
        'mass[0][1]': {'uniform': [1.2, 2.0]}, 'baseline': {'choice': ['thesis', 'cascade']}}))
    rows = []
    for i in range(spec.runs):
        for on in (1, 0):
            row = {'id': i, 'seed': 7, 'adaptation': on, 'mass[0][1]': 1.5,
                   'baseline': 'thesis', 'success': 0.0}
            row.update({m: float('nan') for m in campaign.METRICS})
            row['diverged'] = 1.0
            rows.append(row)
    out = tmp_path / 'o'
    outputs.open_output_dir(out)
    outputs.claim(out, 'runs.csv')
    campaign.append_rows(out / 'runs.csv', spec, rows)
    table = campaign.Table(out / 'runs.csv', spec)
    text = campaign.write_results(spec, table, out, 0.0, Path('s.yaml'))
    assert '| diverged runs | 4 | 4 |' in text
    assert (out / 'cdf_peak_deviation.png').stat().st_size > 0
    assert len(list((out / 'worst').glob('*.yaml'))) == 4


# --- simulate: scenarios --------------------------------------------------------
VEHICLE = dict(BASE, model='nonlinear')


@pytest.mark.parametrize('content, words', [
    (yaml.safe_dump(BASE).encode() + b'# caf\xe9\n', 'not UTF-8'),
    (b'\x89PNG\r\n\x1a\n\x00\x00', 'not UTF-8'),
    (b'duration: 1.0\n\x00\n', 'NUL'),
    (b'duration: [1.0\nrate_hz: 2\n', 'not valid YAML'),
    (nested(MAX_DEPTH + 5).encode(), 'nested deeper'),
    (nested(100_000).encode(), 'nested deeper'),
    (b'a: &x [1, 2]\nb: *x\n', 'aliases'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'rotor_count': 10 ** 400})).encode(),
     'vehicle.rotor_count'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'rotor_count': 17})).encode(),
     'vehicle.rotor_count'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'rotor_speed_max': 1.0e200})).encode(),
     'vehicle.rotor_speed_max'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'thrust_coefficient': 1.0e300})).encode(),
     'vehicle.thrust_coefficient'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'thrust_coefficient': 0.1})).encode(),
     'N, more than 100000 N'),
    (yaml.safe_dump(dict(VEHICLE, vehicle={'rotor_time_constant': 1.0e-300})).encode(),
     'vehicle.rotor_time_constant'),
    (yaml.safe_dump(dict(BASE, state_filter={'altitude_std': 1.0e300,
                                             'acceleration_std': 1.0e-300})).encode(),
     'state_filter.a'),
    (yaml.safe_dump(dict(BASE, mass=[[0.0, 1.0e-300]])).encode(), 'mass[0] value'),
    (yaml.safe_dump(dict(BASE, disturbance=[[0.0, 1.0e300]])).encode(), 'disturbance[0]'),
    (yaml.safe_dump(dict(BASE, setpoint=[[1.0e300, 1.0]])).encode(), 'setpoint[0] time'),
    (yaml.safe_dump(dict(BASE, gamma=[1.0e300] * 5)).encode(), 'gamma[0]'),
    (yaml.safe_dump(dict(BASE, rate_hz=1.0e-300)).encode(), 'rate_hz'),
    (yaml.safe_dump(dict(BASE, noise={'altitude_std': 1.0e300})).encode(),
     'noise.altitude_std'),
    (yaml.safe_dump(dict(BASE, cascade={'speed_p': 1.0e300}, baseline='cascade')).encode(),
     'cascade.speed_p'),
    (yaml.safe_dump(dict(BASE, land_detector={'trigger_time': 1.0e300})).encode(),
     'land_detector.trigger_time'),
])
def test_simulate_refuses_a_hostile_scenario_in_one_line(tmp_path, capsys, content, words):
    code, err = run(simulate.main, [write(tmp_path / 's.yaml', content), '--csv',
                                    tmp_path / 'o.csv'], capsys)
    assert code == 2 and words in err, err
    assert not list(tmp_path.glob('*.csv')) and not list(tmp_path.glob('.*partial*'))


def test_simulate_reads_exponents_without_a_dot_and_a_bom(tmp_path, capsys):
    text = '\ufeff' + yaml.safe_dump(dict(BASE, duration='XDURX')).replace('XDURX', '2e-1')
    code, err = run(simulate.main, [write(tmp_path / 's.yaml', text.encode('utf-8')), '--csv',
                                    tmp_path / 'o.csv'], capsys)
    assert code == 0, err
    assert len((tmp_path / 'o.csv').read_text().splitlines()) == 1 + 21


def test_the_fastest_rotor_accepted_flies_finite(tmp_path, capsys):
    # 1 us rotor lag, sampled at 100 Hz: far beyond RK4's stability, solved exactly.
    scen = dict(VEHICLE, duration=1.0, vehicle={'rotor_time_constant': 1.0e-6})
    code, err = run(simulate.main, [write(tmp_path / 's.yaml', scen), '--csv',
                                    tmp_path / 'o.csv'], capsys)
    assert code == 0, err
    assert 'nan' not in (tmp_path / 'o.csv').read_text().lower()


def test_a_yaml_syntax_error_is_one_line_naming_line_and_column(tmp_path):
    path = write(tmp_path / 's.yaml', b'duration: 1.0\nrate_hz: [250\nmass: 1\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert '\n' not in str(info.value) and 'line 3, column' in str(info.value)


# --- recover: not a bag ------------------------------------------------------------
def not_a_bag(tmp_path: Path, kind: str) -> Path:
    """Folders and files that are no bag, of each kind the tool met."""
    bag = tmp_path / kind
    bag.mkdir()
    if kind == 'text_file':
        (bag / 'notes.txt').write_text('hello')
    elif kind == 'only_metadata':
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    elif kind == 'zero_byte_db3':
        (bag / 'x.db3').write_bytes(b'')
    elif kind == 'truncated_db3':
        record(tmp_path / 'src', 'sqlite3', syncs=2, crash=False)
        (bag / 'x.db3').write_bytes((tmp_path / 'src' / 'src.db3').read_bytes()[:50])
    elif kind == 'random_db3':
        (bag / 'x.db3').write_bytes(bytes(range(256)) * 40)
    elif kind == 'mcap_bad_header':
        record(tmp_path / 'src', 'mcap', syncs=2, crash=False)
        data = bytearray((tmp_path / 'src' / 'src.mcap').read_bytes())
        data[8] = 0x42
        (bag / 'x.mcap').write_bytes(bytes(data))
    elif kind == 'mcap_no_magic':
        (bag / 'x.mcap').write_bytes(b'not an mcap file at all')
    return bag


@pytest.mark.parametrize('force', [False, True])
@pytest.mark.parametrize('kind', ['empty', 'text_file', 'only_metadata', 'zero_byte_db3',
                                  'truncated_db3', 'random_db3', 'mcap_bad_header',
                                  'mcap_no_magic'])
def test_recover_refuses_what_is_not_a_bag_with_or_without_force(tmp_path, capsys, kind,
                                                                 force):
    bag = not_a_bag(tmp_path, kind)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    code, err = run(recover.main, [bag, '--out', tmp_path / 'o'] + ['--force'] * force, capsys)
    assert code == 2, err
    assert not (tmp_path / 'o').exists() and not list(tmp_path.glob('.o.partial*'))
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_recover_and_analyze_read_a_bag_whose_metadata_is_binary(tmp_path, capsys):
    crashed = record(tmp_path / 'bag', 'mcap', syncs=2)
    (crashed / 'metadata.yaml').write_bytes(b'\xff\xfe\x00\x81binary')
    code, err = run(recover.main, [crashed, '--out', tmp_path / 'fixed'], capsys)
    assert code == 0, err
    code, err = run(analyze.main, [crashed, '--out', tmp_path / 'a'], capsys)
    assert code == 2      # not our topics: refused in one line, no UnicodeDecodeError


def test_recover_force_on_a_scrambled_mcap_leaves_no_half_written_output(tmp_path, capsys):
    record(tmp_path / 'bag', 'mcap', syncs=4, crash=False)
    path = tmp_path / 'bag' / 'bag.mcap'
    data = bytearray(path.read_bytes())
    for k in range(100):
        data[200 + 97 * k] ^= 0xFF
    path.write_bytes(bytes(data))
    code, err = run(recover.main, [tmp_path / 'bag', '--out', tmp_path / 'o', '--force'],
                    capsys)
    assert code in (0, 2), err
    leftovers = [p.name for p in tmp_path.iterdir() if 'partial' in p.name]
    assert not leftovers
    if code == 0:
        assert (tmp_path / 'o' / 'metadata.yaml').exists()
    else:
        assert not (tmp_path / 'o').exists()


def test_analyze_refuses_a_binary_metadata_yaml_in_one_line(tmp_path, capsys):
    record(tmp_path / 'bag', 'mcap', syncs=1, crash=False)
    (tmp_path / 'bag' / 'metadata.yaml').write_bytes(b'\x00\xff\xfe binary')
    code, err = run(analyze.main, [tmp_path / 'bag', '--out', tmp_path / 'o'], capsys)
    assert code == 2 and str(tmp_path / 'bag') in err
    assert not (tmp_path / 'o').exists()


def test_outputs_are_staged_and_a_failure_leaves_nothing(tmp_path):
    target = tmp_path / 'out'
    with pytest.raises(RuntimeError):
        with outputs.StagedOutput(target) as stage:
            stage.claim('a.txt')[0].write_text('half')
            raise RuntimeError('the command failed here')
    assert not target.exists() and [p.name for p in tmp_path.iterdir()] == []
    with outputs.StagedOutput(target) as stage:
        stage.claim('a.txt')[0].write_text('whole')
        stage.commit()
    with outputs.StagedOutput(target) as stage:           # merged over its own entries
        stage.claim('b.txt')[0].write_text('second')
        stage.commit()
    assert sorted(p.name for p in target.iterdir()) == [outputs.MARKER, 'a.txt', 'b.txt']
    shutil.rmtree(target)
