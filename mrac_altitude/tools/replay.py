"""
Replay MRAC-OBA over a recorded flight: what it would have estimated and commanded.

    python -m mrac_altitude replay SOURCE [--params FILE | -p name:=value ...]
        [--compare name:=value ...] [--out DIR] [--rate HZ] [--mass KG]
        [--map FILE | --state-topic T --thrust-topic T ...]

SOURCE is a PX4 ULog (``.ulg``), a bag of the package's recorder, or any
rosbag2 bag with a mapping (docs/REPLAY.md).  The augmenter's parameters are
the node's (``--params`` takes a ROS 2 parameter file, its ``augmenter``
section); ``--compare`` adds one run per assignment beside the first.  Prints
the table and writes DIR/report.md, DIR/replay.csv (one row per sample and
run) and DIR/fig_replay.png.  Exit code 2 with one line for input it cannot
use (naming what is missing), nothing written; 1 when the output could not
be written.
"""

import argparse
import csv
import math
from pathlib import Path
import sys
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import yaml

from .analyze import format_markdown, format_text
from ..core.adaptive_law import RobustConfig
from ..core.augmenter import check_gamma, DEFAULT_GAMMA, DEFAULT_TRANSITION_TIME
from ..core.design import check_rate, DesignError, THESIS_K1, THESIS_NOMINAL_MASS
from ..core.land_detector import LandDetectorParams
from ..core.models import augmenter_robust, reference_input_offset, REFERENCE_MODELS
from ..core.plant import DEFAULT_THRUST_LIMITS
from ..core.replay import (DEFAULT_STATE_TIMEOUT, RecordedFlight, replay_flight,
                           ReplayConfig, ReplayResult, time_within)
from ..io.bags import BagError, BagNeedsRecovery
from ..io.outputs import OutputError, StagedOutput
from ..io.recovery import recover_bag, RecoveryError
from ..io.replay_sources import (BagMapping, is_own_bag, logged_weights, mapped_bag_flight,
                                 MappingError, own_bag_flight)
from ..io.ulog import load_ulog, thrust_newton, thrust_normalised, UlogError

HOVER_BAND = 0.02
"""Band (normalised thrust) of the time-to-final comparison with PX4."""
DEFAULT_ULOG_RATE = 100.0
"""Replay rate (Hz) of a ULog unless --rate says otherwise."""
ULOG_DEFAULTS = {'reference_model': 'nominal', 'k1': [0.0, 0.0]}
"""A PX4 vehicle carries its own hover feedforward: the nominal reference model."""
DEFAULTS = {
    'adaptation_enabled': True, 'on_disable': 'freeze', 'gamma': list(DEFAULT_GAMMA),
    'initial_weights': [0.0] * 5, 'nominal_mass': THESIS_NOMINAL_MASS, 'k1': list(THESIS_K1),
    'reference_model': 'thesis', 'transition_time': DEFAULT_TRANSITION_TIME,
    'state_timeout': DEFAULT_STATE_TIMEOUT, 'thrust_min': DEFAULT_THRUST_LIMITS[0],
    'thrust_max': DEFAULT_THRUST_LIMITS[1], 'land_detector.enabled': False,
}
"""The augmenter node's defaults of the parameters a replay uses."""
DESIGN_KEYS = ('observer_design', 'observer_gain', 'observer_poles', 'lyapunov_q',
               'baseline_design', 'poles', 'gains')
LAND_KEYS = tuple(f'land_detector.{name}' for name in LandDetectorParams.__dataclass_fields__)
IGNORED = ('max_future', 'state_frame', 'publish_command', 'diagnostics_period', 'delay_margin',
           'guard_trip_count', 'guard_window', 'guard_resume_after', 'weights_file',
           'weights_overwrite', 'weights_save_period', 'warm_start_wait', 'altitude_limit',
           'vertical_speed_limit', 'use_sim_time')
"""Parameters of the node a replay has no use for (real-time rules, files)."""


class ReplayInputError(ValueError):
    """Input the replay cannot use; one line."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of the replay."""
    p = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n')[1])
    p.add_argument('source', type=Path, help='.ulg, or a rosbag2 folder, .mcap or .db3')
    p.add_argument('--params', type=Path, help="ROS 2 parameter file (its augmenter's section)")
    p.add_argument('-p', dest='assign', action='append', default=[], metavar='NAME:=VALUE',
                   help='one augmenter parameter (after --params)')
    p.add_argument('--compare', nargs='+', default=[], metavar='NAME:=VALUE',
                   help='further runs, one per assignment, side by side')
    p.add_argument('--out', type=Path, default=Path('replay'), help='output directory')
    p.add_argument('--rate', type=float, help='replay rate (Hz); ULog default '
                   f'{DEFAULT_ULOG_RATE:g}, a bag its own')
    p.add_argument('--mass', type=float, help='stated mass (kg) of a normalised thrust '
                   '(default: nominal_mass)')
    p.add_argument('--hover-thrust', type=float, help='normalised hover thrust (ULog default: '
                   'MPC_THR_HOVER)')
    p.add_argument('--recover', action='store_true',
                   help='recover a crashed bag into DIR/recovered/ and replay that')
    p.add_argument('--map', type=Path, help='mapping file of a foreign bag')
    p.add_argument('--state-topic')
    p.add_argument('--speed-topic')
    p.add_argument('--thrust-topic')
    p.add_argument('--frame', choices=('enu', 'ned'))
    p.add_argument('--thrust-scale', type=float)
    return p


def parse_assignment(text: str) -> Tuple[str, object]:
    """'name:=value' -> (name, YAML value); ReplayInputError otherwise."""
    name, sep, value = text.partition(':=')
    if not sep or not name:
        raise ReplayInputError(f'{text!r}: expected name:=value')
    try:
        return name.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise ReplayInputError(f'{text!r}: the value is not YAML') from None


def params_file(path: Path) -> Dict:
    """Return the augmenter's ros__parameters of a ROS 2 parameter file."""
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ReplayInputError(f'--params {path}: {str(exc).splitlines()[0]}') from None
    if not isinstance(data, dict):
        raise ReplayInputError(f'--params {path}: not a ROS 2 parameter file')
    for key, section in data.items():
        if (str(key).split('/')[-1] == 'augmenter' and isinstance(section, dict)
                and isinstance(section.get('ros__parameters'), dict)):
            return dict(section['ros__parameters'])
    raise ReplayInputError(f'--params {path}: no augmenter section with ros__parameters')


def check_names(values: Dict, where: str) -> None:
    """Raise ReplayInputError for a parameter the augmenter does not have."""
    known = set(DEFAULTS) | set(DESIGN_KEYS) | set(LAND_KEYS) | set(IGNORED)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ReplayInputError(f'{where}: unknown augmenter parameter(s) {", ".join(unknown)}')


def make_config(values: Dict, rate_hz: float) -> ReplayConfig:
    """Return the ReplayConfig of the node's parameter values (ReplayInputError: the rule)."""
    from ..ros.params import design_from          # the node's design rules, not rclpy's
    from ..core.options import parse_options
    v = dict(values)
    gamma = v['gamma']
    if isinstance(gamma, (int, float)) and not isinstance(gamma, bool):
        gamma = [float(gamma)] * 5
    try:
        check_gamma(gamma)
        if v['reference_model'] not in REFERENCE_MODELS:
            raise ValueError(f"reference_model must be one of {', '.join(REFERENCE_MODELS)}, "
                             f"got {v['reference_model']!r}")
        design = design_from({k: v[k] for k in ('nominal_mass', 'k1') + DESIGN_KEYS if k in v})
        check_rate(design, rate_hz)
        offset = reference_input_offset(v['reference_model'], design)
        if not float(v['thrust_min']) < float(v['thrust_max']):
            raise ValueError(f"thrust_min ({v['thrust_min']:g} N) must be below thrust_max "
                             f"({v['thrust_max']:g} N)")
        robust = augmenter_robust(offset, RobustConfig(),
                                  (float(v['thrust_min']), float(v['thrust_max'])))
        land = parse_options('land_detector', {k.split('.', 1)[1]: v[k] for k in LAND_KEYS
                                               if k in v}, LandDetectorParams)
        return ReplayConfig(design=design, gamma=gamma, on_disable=v['on_disable'],
                            initial_weights=v['initial_weights'], robust=robust,
                            transition_time=float(v['transition_time']),
                            state_timeout=float(v['state_timeout']), input_offset=offset,
                            land_detector=land if v['land_detector.enabled'] else None,
                            enabled=bool(v['adaptation_enabled']))
    except DesignError as exc:
        raise ReplayInputError(f'the design cannot run at {rate_hz:g} Hz or is refused: '
                               f'{exc}') from None
    except (ValueError, TypeError, KeyError) as exc:
        raise ReplayInputError(f'bad parameter: {exc}') from None


class Source:
    """A loaded source: the flight, what it says about itself, and what to compare with."""

    def __init__(self, kind: str, flight: RecordedFlight, rate_hz: float,
                 defaults: Dict, notes: List[str], logged: Optional[Dict] = None,
                 ulog=None) -> None:
        """Keep the loaded parts."""
        self.kind, self.flight, self.rate_hz = kind, flight, rate_hz
        self.defaults, self.notes = defaults, notes
        self.logged = logged or {}
        self.ulog = ulog


def load_source(ns, stage: StagedOutput, base: Dict) -> Source:
    """Load SOURCE (ULog, own bag or mapped bag); ReplayInputError or UlogError/BagError."""
    path = ns.source
    if path.suffix == '.ulg':
        mass = ns.mass or float(base.get('nominal_mass', THESIS_NOMINAL_MASS))
        rate = ns.rate or DEFAULT_ULOG_RATE
        u = load_ulog(path, rate, mass, ns.hover_thrust)
        notes = [f'ULog {path.name}: airborne segment {u.segment[0]:.2f}-{u.segment[1]:.2f} s '
                 f'of {len(u.segments)}, vehicle_local_position at {u.position_rate_hz:.1f} Hz '
                 f'resampled to {rate:g} Hz, thrust from {u.thrust_source}, MPC_THR_HOVER '
                 f'{u.hover_share:g} = {mass:g} kg x g (THR_MDL_FAC {u.curve_factor:g})']
        defaults = dict(ULOG_DEFAULTS, nominal_mass=mass, thrust_min=0.0,
                        thrust_max=float(thrust_newton(1.0, u.hover_share, mass,
                                                       u.curve_factor)))
        return Source('ulog', u.flight, rate, defaults, notes, ulog=u)
    if not path.exists():
        raise ReplayInputError(f'{path}: no such file or directory')
    mapped = ns.map or ns.state_topic or ns.thrust_topic
    if not mapped and not is_own_bag(path):
        raise ReplayInputError(f'{path}: not a bag of the package (no state and '
                               'thrust/baseline topics): give a mapping (--map FILE or '
                               '--state-topic/--thrust-topic)')
    if mapped:
        mapping = BagMapping.load(ns.map, state_topic=ns.state_topic,
                                  speed_topic=ns.speed_topic, thrust_topic=ns.thrust_topic,
                                  frame=ns.frame, thrust_scale=ns.thrust_scale,
                                  mass=ns.mass)
        got = mapped_bag_flight(path, mapping)
        kind = 'bag (mapped)'
    else:
        try:
            got = own_bag_flight(path)
        except BagNeedsRecovery:
            if not ns.recover:
                raise
            recovered, = stage.claim('recovered')
            recovered.mkdir()
            report = recover_bag(path, recovered / f'{path.stem}_recovered')
            print(f'replay: {path}: ' + report.text(), file=sys.stderr)
            got = own_bag_flight(recovered / f'{path.stem}_recovered')
        kind = 'bag (own)'
    if ns.rate and abs(ns.rate - got.rate_hz) > 1e-6 * got.rate_hz:
        raise ReplayInputError(f'--rate {ns.rate:g}: a bag is replayed at its own rate '
                               f'({got.rate_hz:.6g} Hz)')
    notes = [f'{kind} {path}: {got.flight.t.size} samples at {got.rate_hz:.4g} Hz']
    return Source(kind, got.flight, got.rate_hz, {}, notes, logged=got.logged)


def run_set(source: Source, values: Dict) -> ReplayResult:
    """Replay one parameter set over the source."""
    return replay_flight(source.flight, make_config(values, source.rate_hz))


def _fmt(x, fmt: str = '.4f') -> str:
    return '-' if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def hover_comparison(source: Source, result: ReplayResult, mass: float) -> Dict:
    """Normalised hover thrust, replayed and PX4's: final values and time to the 0.02 band."""
    u = source.ulog
    ours = thrust_normalised(result.hover_thrust, u.hover_share, mass, u.curve_factor)
    start, end = u.segment
    out = {'ours': ours, 'final_ours': float(ours[-1]),
           't_ours': _since(time_within(result.t, ours, HOVER_BAND), start)}
    if u.px4_hover is not None:
        inside = (u.px4_hover_t >= start) & (u.px4_hover_t <= end)
        px4_t, px4 = u.px4_hover_t[inside], u.px4_hover[inside]
        finite = np.isfinite(px4)
        if np.any(finite):
            out['final_px4'] = float(px4[finite][-1])
            out['t_px4'] = _since(time_within(px4_t, px4, HOVER_BAND), start)
            out['px4_t'], out['px4'] = px4_t, px4
    return out


def _since(t: Optional[float], start: float) -> Optional[float]:
    return None if t is None else t - start


def table(source: Source, labels: Sequence[str], results: Sequence[ReplayResult],
          values: Sequence[Dict]) -> Tuple[List[str], List[List[str]], List[Dict]]:
    """Side-by-side table of the runs; also the hover comparisons (ULogs)."""
    header = ['quantity'] + list(labels)
    rows: List[List[str]] = []

    def add(name: str, cells) -> None:
        rows.append([name] + list(cells))

    add('final What^T f (N, up)', (_fmt(r.matched_uncertainty[-1], '.3f') for r in results))
    add('final hover thrust, estimated (N, up)', (_fmt(r.hover_thrust[-1], '.3f')
                                                  for r in results))
    add('final weights What', (' '.join(f'{w:.4g}' for w in r.weights[-1]) for r in results))
    add('RMS u_a (N)', (_fmt(float(np.sqrt(np.mean(r.thrust_adaptive ** 2))), '.3f')
                        for r in results))
    add('peak |u_a| (N)', (_fmt(float(np.max(np.abs(r.thrust_adaptive))), '.3f')
                           for r in results))
    add('faults', (str(len(r.faults)) for r in results))
    hovers = []
    if source.ulog is not None:
        hovers = [hover_comparison(source, r, float(v['nominal_mass']))
                  for r, v in zip(results, values)]
        add('final hover thrust, replayed (normalised)', (_fmt(h['final_ours']) for h in hovers))
        add("final hover thrust, PX4's estimate", (_fmt(h.get('final_px4')) for h in hovers))
        add('replayed - PX4 at the end', (_fmt(h['final_ours'] - h['final_px4'])
                                          if 'final_px4' in h else '-' for h in hovers))
        add(f'time to within {HOVER_BAND:g} of final, replayed (s)',
            (_fmt(h['t_ours'], '.2f') for h in hovers))
        add(f"time to within {HOVER_BAND:g} of final, PX4's (s)",
            (_fmt(h.get('t_px4'), '.2f') for h in hovers))
    logged_u_a = source.logged.get('thrust_adaptive')
    if logged_u_a is not None:
        w = logged_weights(source.logged)
        add('max |u_a - logged thrust/adaptive| (N)',
            (_fmt(_max_abs(r.thrust_adaptive, logged_u_a), '.3g') for r in results))
        add('max |What - logged augmenter/weights|',
            ('-' if w is None else _fmt(_max_abs(r.weights, w), '.3g') for r in results))
    return header, rows, hovers


def _max_abs(a: np.ndarray, b: np.ndarray) -> float:
    d = np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else float('nan')


def write_csv(path: Path, source: Source, labels, results, hovers) -> None:
    """One row per sample and run (ENU, SI)."""
    f = source.flight
    names = ['run', 't', 'altitude', 'vertical_speed', 'thrust_baseline', 'ref_altitude',
             'ref_vertical_speed', 'thrust_adaptive', 'matched_uncertainty', 'hover_thrust',
             'authority', 'adaptation_enabled', 'w_g', 'w_z', 'w_w', 'w_ub', 'w_1']
    if hovers:
        names += ['hover_thrust_normalised', 'px4_hover_thrust']
    with path.open('w', newline='') as out:
        writer = csv.writer(out)
        writer.writerow(names)
        for j, (label, r) in enumerate(zip(labels, results)):
            extra = []
            if hovers:
                h = hovers[j]
                px4 = (np.interp(r.t, h['px4_t'], h['px4'], left=np.nan, right=np.nan)
                       if 'px4' in h else np.full(r.t.size, np.nan))
                extra = [h['ours'], px4]
            cols = [r.t, f.altitude, f.vertical_speed, f.thrust_baseline, r.ref_altitude,
                    r.ref_vertical_speed, r.thrust_adaptive, r.matched_uncertainty,
                    r.hover_thrust, r.authority, r.enabled.astype(float)] \
                + [r.weights[:, i] for i in range(5)] + extra
            for k in range(r.t.size):
                writer.writerow([label] + [repr(float(c[k])) for c in cols])


def main(args: Optional[List[str]] = None) -> int:
    """Run the replay; returns the process exit code."""
    ns = build_parser().parse_args(args)
    try:
        with StagedOutput(ns.out) as stage:         # io/outputs.py: whole or nothing
            return _replay(ns, stage)
    except OutputError as exc:
        print(f'replay: error: --out {exc}', file=sys.stderr)
        return 2
    except (ReplayInputError, UlogError, BagError, MappingError, RecoveryError,
            ValueError) as exc:     # ValueError: RecordedFlight naming a non-finite sample
        print(f'replay: error: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'replay: error: could not write {exc.filename or ns.out}: '
              f'{exc.strerror or exc}', file=sys.stderr)
        return 1


def _replay(ns, stage: StagedOutput) -> int:
    given: Dict = {}
    if ns.params:
        given.update(params_file(ns.params))
        check_names(given, f'--params {ns.params}')
    for text in ns.assign:
        name, value = parse_assignment(text)
        check_names({name: value}, f'-p {text}')
        given[name] = value
    compare = [parse_assignment(text) for text in ns.compare]
    for (name, value), text in zip(compare, ns.compare):
        check_names({name: value}, f'--compare {text}')
    source = load_source(ns, stage, given)
    base = dict(DEFAULTS, **source.defaults, **given)
    sets = [base] + [dict(base, **{name: value}) for name, value in compare]
    labels = ['given' if not compare else 'base'] + list(ns.compare)
    results = [run_set(source, values) for values in sets]
    header, rows, hovers = table(source, labels, results, sets)
    print('\n'.join(source.notes))
    print(format_text(header, rows))
    from . import plots
    out = stage.path
    stage.claim('report.md', 'replay.csv', 'fig_replay.png')
    write_csv(out / 'replay.csv', source, labels, results, hovers)
    plots.replay_figure(source.flight, labels, results, hovers, out / 'fig_replay.png',
                        source.logged)
    md = ['# Replay', '', *source.notes, '', format_markdown(header, rows), '',
          '![replay](fig_replay.png)', '']
    (out / 'report.md').write_text('\n'.join(md))
    stage.commit()
    print(f'wrote {ns.out / "report.md"}, {ns.out / "replay.csv"} and '
          f'{ns.out / "fig_replay.png"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
