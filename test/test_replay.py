"""The replay executable: own bags (round trip), mapped bags, ULogs, bad input."""

import csv
from pathlib import Path

from mrac_altitude.core.replay import replay_flight
from mrac_altitude.io.replay_sources import load_flight, logged_weights, own_bag_flight
from mrac_altitude.io.ulog import load_ulog, thrust_normalised
from mrac_altitude.tools import replay
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores
from shared_data import shared_dir
import yaml

ROOT = Path(__file__).resolve().parents[1]
TOGGLE_BAG = ROOT / 'test' / 'data' / 'replay_toggle_bag'
"""A lockstep flight at 100 Hz, adaptation switched off and on live (bench/replay_roundtrip.py)."""
PARAMS = ROOT / 'config' / 'mrac_altitude.yaml'
REALULOGS = shared_dir('realulogs')
REALBAGS = shared_dir('realbags')
TS = get_typestore(Stores.ROS2_JAZZY)


def run(capsys, *args):
    code = replay.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in err, err
    assert lines[0].startswith('replay: error: ')
    return lines[0]


def test_own_bag_round_trip_across_a_live_toggle():
    got = own_bag_flight(TOGGLE_BAG)
    switch = got.flight.adaptation_enabled
    assert {0.0, 1.0} <= set(np.unique(switch)), 'the bag must hold a live toggle'
    values = dict(replay.DEFAULTS, **replay.params_file(PARAMS))
    result = replay_flight(got.flight, replay.make_config(values, got.rate_hz))
    logged = got.logged
    assert np.max(np.abs(result.thrust_adaptive - logged['thrust_adaptive'])) < 1e-9
    assert np.max(np.abs(result.weights - logged_weights(logged))) < 1e-9
    off = np.flatnonzero(switch == 0.0)
    assert np.all(result.thrust_adaptive[off[-1]] == 0.0)     # faded out while off


def test_own_bag_cli_writes_report_csv_figure(capsys, tmp_path):
    out = tmp_path / 'out'
    code, text, err = run(capsys, TOGGLE_BAG, '--params', PARAMS, '--out', out,
                          '--compare', 'gamma:=1000')
    assert code == 0, err
    assert 'max |u_a - logged thrust/adaptive| (N)' in text
    assert {p.name for p in out.iterdir()} >= {'report.md', 'replay.csv', 'fig_replay.png'}
    rows = list(csv.DictReader((out / 'replay.csv').open()))
    assert {r['run'] for r in rows} == {'base', 'gamma:=1000'}
    assert len(rows) == 2 * 801
    # an existing output that is not ours is never replaced
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    (foreign / 'notes.txt').write_text('mine')
    code, _, err = run(capsys, TOGGLE_BAG, '--out', foreign)
    assert code == 2 and 'did not write' in one_line_error(err)
    assert [p.name for p in foreign.iterdir()] == ['notes.txt']


def _uncompressed_copy(dst: Path) -> None:
    """Write the toggle bag uncompressed (as the recorder writes it) to dst."""
    with AnyReader([TOGGLE_BAG], default_typestore=TS) as reader:
        writer = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=TS)
                 for c in reader.connections}
        for conn, t, raw in reader.messages():
            writer.write(conns[conn.id], t, raw)
        writer.close()


def test_crashed_bag_is_replayed_after_recovery(capsys, tmp_path):
    crashed = tmp_path / 'crashed'
    _uncompressed_copy(crashed)
    (crashed / 'metadata.yaml').unlink()            # the recorder died before closing
    code, _, err = run(capsys, crashed, '--out', tmp_path / 'refused')
    assert code == 2 and 'recover' in one_line_error(err)
    assert not (tmp_path / 'refused').exists()
    out = tmp_path / 'out'
    code, text, err = run(capsys, crashed, '--params', PARAMS, '--recover', '--out', out)
    assert code == 0, err
    assert (out / 'recovered').is_dir()
    row = next(line for line in text.splitlines()
               if line.startswith('max |u_a - logged thrust/adaptive|'))
    assert float(row.split()[-1]) < 1e-9


def _mapped_bag(path: Path, normalised: bool, twist: bool = False) -> dict:
    """Write a foreign bag: PoseStamped (NED z), a Float64 normalised thrust or a WrenchStamped."""
    ours = load_flight(TOGGLE_BAG)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    pose = writer.add_connection('/vehicle/pose', 'geometry_msgs/msg/PoseStamped', typestore=TS)
    kind = 'std_msgs/msg/Float64' if normalised else 'geometry_msgs/msg/WrenchStamped'
    thrust = writer.add_connection('/vehicle/thrust', kind, typestore=TS)
    speed = writer.add_connection('/vehicle/twist', 'geometry_msgs/msg/TwistStamped',
                                  typestore=TS) if twist else None
    Pose, Header, Time = (TS.types[n] for n in ('geometry_msgs/msg/PoseStamped',
                                                'std_msgs/msg/Header',
                                                'builtin_interfaces/msg/Time'))
    Point, Quat = TS.types['geometry_msgs/msg/Point'], TS.types['geometry_msgs/msg/Quaternion']
    t0 = 1_700_000_000 * 10**9
    for k, (t, alt, u_b) in enumerate(zip(ours['t'], ours['altitude'], ours['thrust_total'])):
        ns = t0 + int(round(t * 1e9))
        header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='map')
        msg = TS.types['geometry_msgs/msg/Pose'](position=Point(x=0.0, y=0.0, z=-alt),
                                                 orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0))
        writer.write(pose, ns, TS.serialize_cdr(Pose(header=header, pose=msg),
                                                pose.msgtype))
        if speed is not None:
            V3 = TS.types['geometry_msgs/msg/Vector3']
            v_ned = -ours['vertical_speed'][k]
            zero = V3(x=0.0, y=0.0, z=0.0)
            tw = TS.types['geometry_msgs/msg/Twist'](linear=V3(x=0.0, y=0.0, z=v_ned),
                                                     angular=zero)
            writer.write(speed, ns, TS.serialize_cdr(
                TS.types['geometry_msgs/msg/TwistStamped'](header=header, twist=tw),
                speed.msgtype))
        if not np.isfinite(u_b):
            continue
        if normalised:
            out = TS.types['std_msgs/msg/Float64'](data=-u_b / (1.51 * 9.81) * 0.5)
        else:
            V3 = TS.types['geometry_msgs/msg/Vector3']
            out = TS.types['geometry_msgs/msg/WrenchStamped'](
                header=header, wrench=TS.types['geometry_msgs/msg/Wrench'](
                    force=V3(x=0.0, y=0.0, z=-u_b), torque=V3(x=0.0, y=0.0, z=0.0)))
        writer.write(thrust, ns, TS.serialize_cdr(out, thrust.msgtype))
    writer.close()
    return ours


@pytest.mark.parametrize('normalised, twist', [(False, False), (True, False), (True, True)])
def test_mapped_bag_with_a_mapping_file(capsys, tmp_path, normalised, twist):
    bag = tmp_path / 'foreign'
    ours = _mapped_bag(bag, normalised, twist)
    mapping = {'state_topic': '/vehicle/pose', 'thrust_topic': '/vehicle/thrust',
               'frame': 'ned', 'speed_topic': '/vehicle/twist' if twist else ''}
    if normalised:
        mapping.update(thrust_hover=0.5, mass=1.51)
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump(mapping))
    out = tmp_path / 'out'
    code, text, err = run(capsys, bag, '--map', tmp_path / 'map.yaml', '--out', out)
    assert code == 0, err
    rows = list(csv.DictReader((out / 'replay.csv').open()))
    alt = np.array([float(r['altitude']) for r in rows])
    thrust = np.array([float(r['thrust_baseline']) for r in rows])
    assert alt == pytest.approx(ours['altitude'], abs=1e-9)
    finite = np.isfinite(ours['thrust_total'])
    assert thrust[finite] == pytest.approx(ours['thrust_total'][finite], rel=1e-6)
    speed = np.array([float(r['vertical_speed']) for r in rows])
    if twist:
        assert speed == pytest.approx(ours['vertical_speed'], abs=1e-12)
    else:       # differentiated from the position
        assert speed[100:700] == pytest.approx(ours['vertical_speed'][100:700], abs=0.05)


def test_mapped_bag_missing_or_mistyped_topic(capsys, tmp_path):
    bag = tmp_path / 'foreign'
    _mapped_bag(bag, True)
    code, _, err = run(capsys, bag, '--state-topic', '/vehicle/odom', '--thrust-topic',
                       '/vehicle/thrust', '--out', tmp_path / 'o1')
    assert code == 2 and 'no state topic /vehicle/odom' in one_line_error(err)
    code, _, err = run(capsys, bag, '--state-topic', '/vehicle/thrust', '--thrust-topic',
                       '/vehicle/thrust', '--out', tmp_path / 'o2')
    line = one_line_error(err)
    assert code == 2 and 'state topic /vehicle/thrust is std_msgs/msg/Float64, not' in line
    assert not (tmp_path / 'o1').exists() and not (tmp_path / 'o2').exists()


def test_foreign_bag_without_mapping(capsys, tmp_path):
    bag = REALBAGS / 'ros2_jazzy_tutorial_subset'
    if not bag.is_dir():
        pytest.skip(f'{bag} not present (the real bags of ../shared/realbags)')
    code, _, err = run(capsys, bag, '--out', tmp_path / 'o')
    assert code == 2 and 'give a mapping' in one_line_error(err)


def _ulog(name: str) -> Path:
    path = REALULOGS / name
    if not path.is_file():
        pytest.skip(f'{path} not present (the real ULogs of ../shared/realulogs)')
    return path


def test_ulog_rate_the_design_cannot_run_at(capsys, tmp_path):
    code, _, err = run(capsys, _ulog('sample_px4_events.ulg'), '--rate', '10',
                       '--out', tmp_path / 'o')
    line = one_line_error(err)
    assert code == 2 and 'cannot run at 10 Hz' in line and 'too fast for 10 Hz' in line
    assert not (tmp_path / 'o').exists()


def test_ulog_ground_log_and_truncated_log(capsys, tmp_path):
    code, _, err = run(capsys, _ulog('sample.ulg'), '--out', tmp_path / 'o')
    assert code == 2 and 'no airborne segment: landed throughout' in one_line_error(err)
    cut = tmp_path / 'cut.ulg'
    cut.write_bytes(_ulog('sample_px4_events.ulg').read_bytes()[:20000])
    code, _, err = run(capsys, cut, '--out', tmp_path / 'o')
    assert code == 2 and 'pyulog' in one_line_error(err)
    assert not (tmp_path / 'o').exists()


def test_ulog_hover_thrust_against_px4(capsys, tmp_path):
    """The docs/REPLAY.md numbers: in the air both agree; at the end only a slow Gamma does."""
    path = _ulog('sample_px4_events.ulg')
    out = tmp_path / 'out'
    code, text, err = run(capsys, path, '--out', out, '--compare', 'gamma:=30')
    assert code == 0, err
    assert (out / 'fig_replay.png').stat().st_size > 10_000
    rows = {line[:45].strip(): line[45:].split() for line in text.splitlines()}
    final_default, final_slow = (float(v) for v in
                                 rows['final hover thrust, replayed (normalised)'])
    px4 = float(rows["final hover thrust, PX4's estimate"][0])
    assert px4 == pytest.approx(0.4754, abs=1e-3)
    assert abs(final_slow - px4) < 0.02
    assert abs(final_default - px4) > 0.2           # it followed the ground's reaction
    # in the air (before the touchdown at about 25.8 s) the default agrees with PX4
    u = load_ulog(path, 100.0, 1.51)
    table = list(csv.DictReader((out / 'replay.csv').open()))
    base = [r for r in table if r['run'] == 'base']
    t = np.array([float(r['t']) for r in base])
    ours = np.array([float(r['hover_thrust_normalised']) for r in base])
    air = (t > 23.0) & (t < 25.7)
    px4_air = np.interp(t[air], u.px4_hover_t, u.px4_hover)
    assert np.max(np.abs(ours[air] - px4_air)) < 0.015     # measured 0.011
    assert thrust_normalised(1.51 * 9.81, 0.5, 1.51) == 0.5


def test_mapped_odometry_and_wrench_is_the_own_reading(capsys, tmp_path):
    """The package's own topics given as a mapping read as the package reads them."""
    out = tmp_path / 'out'
    code, _, err = run(capsys, TOGGLE_BAG, '--state-topic', '/state', '--thrust-topic',
                       '/thrust/baseline', '--out', out)
    assert code == 0, err
    ours = load_flight(TOGGLE_BAG)
    rows = list(csv.DictReader((out / 'replay.csv').open()))
    for column in ('altitude', 'vertical_speed', 'thrust_baseline'):
        got = np.array([float(r[column]) for r in rows])
        assert got == pytest.approx(ours[column], abs=1e-12), column
