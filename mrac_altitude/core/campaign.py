"""
Monte Carlo campaigns: the spec, the draws and the work of one batch (ROS-free).

Spec (YAML)::

    base: {...}                 # a scenario mapping, or
    base_file: thesis.yaml      #   a scenario file (relative to the spec)
    runs: 1000                  # number of draws; each runs with adaptation on and off
    seed: 1                     # draw i uses numpy.random.default_rng([seed, i])
    tolerance: 0.05             # m: a run succeeds if peak_deviation <= tolerance
    metrics_start: 3.0          # s: the metrics window starts here (core.batch)
    batch_size: 250             # draws per task (the vectorised simulator's batch)
    distributions:              # any scalar of the base scenario, by path
      mass[2][1]: {uniform: [1.2, 2.2]}
      disturbance[1][0],disturbance[2][0]: {uniform: [8.0, 12.0]}   # one value, two places
      noise.altitude_std: {normal: [0.005, 0.002], min: 0.0}
      baseline: {choice: [thesis, cascade]}
      gamma[*]: {choice: [3000.0, 10000.0]}                       # every element

A path is keys separated by dots and list indices in brackets; ``[*]`` sets
every element of a list.  Missing mappings on the way are created (so
``noise.altitude_std`` works on a base without ``noise``).  Each draw also
gets its own seed for the scenario's ``noise``, ``state_filter`` and
``faults`` (when those are present), derived from its generator, so draws
do not share noise realisations.  Runs are keyed by (id, seed).
"""

import copy
import dataclasses
import hashlib
import json
from pathlib import Path
import re
from typing import Any, Dict, List, Mapping, Sequence, Tuple, Union

import numpy as np

from .batch import BatchRun, METRICS, scalar_metrics, simulate_batch
from .scenario import MAX_DURATION_S, MAX_SEED, parse_scenario, ScenarioError
from .simulation import simulate
from .yamlload import read_yaml, YamlInputError

SPEC_KEYS = ('base', 'base_file', 'runs', 'seed', 'tolerance', 'metrics_start', 'batch_size',
             'distributions')
DISTRIBUTIONS = ('uniform', 'normal', 'choice')
SEEDED_SECTIONS = ('noise', 'state_filter', 'faults')
SCALAR_MODELS = ('rotorpy',)
"""Models the batch simulator does not fly: their runs go through ``simulate``."""
MAX_RUNS = 10_000_000
MAX_SPEC_SEED = 2 ** 63 - 1
MAX_BATCH_SIZE = 100_000
"""Most draws per task (one vectorised pass holds batch_size x samples states)."""
MAX_TOLERANCE_M = 1.0e4
MAX_PARAMETER = 1.0e15
"""Largest |value| of a distribution parameter or bound (a sampled key has its own range)."""
MAX_CHOICES = 10_000


class CampaignSpecError(ValueError):
    """A campaign spec that does not follow the schema; the message names the key."""


@dataclasses.dataclass(frozen=True)
class Distribution:
    """One sampled quantity: paths it is written to, its kind and parameters."""

    key: str
    paths: Tuple[Tuple, ...]
    kind: str
    params: Tuple
    lower: float = -np.inf
    upper: float = np.inf

    def draw(self, rng: np.random.Generator) -> Any:
        """Draw one value."""
        if self.kind == 'uniform':
            return float(rng.uniform(self.params[0], self.params[1]))
        if self.kind == 'normal':
            return float(np.clip(rng.normal(self.params[0], self.params[1]), self.lower,
                                 self.upper))
        choice = self.params[int(rng.integers(len(self.params)))]
        return choice


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec."""

    base: dict
    runs: int
    seed: int
    tolerance: float
    metrics_start: float
    batch_size: int
    distributions: Tuple[Distribution, ...]
    digest: str
    """Hash of everything that decides the results (for resuming)."""


_TOKEN = re.compile(r'([^.\[\]]+)|\[(\*|\d+)\]')


def parse_path(key: str) -> Tuple:
    """Split 'a.b[2][*]' into ('a', 'b', 2, '*'); CampaignSpecError if malformed."""
    parts, pos = [], 0
    text = key.strip()
    while pos < len(text):
        if text[pos] == '.' and parts:
            pos += 1
        m = _TOKEN.match(text, pos)
        if not m:
            raise CampaignSpecError(f'distributions.{key}: not a path (keys.with.dots[0])')
        parts.append(m.group(1) if m.group(1) is not None else
                     ('*' if m.group(2) == '*' else int(m.group(2))))
        pos = m.end()
    if not parts or not isinstance(parts[0], str):
        raise CampaignSpecError(f'distributions.{key}: a path starts with a scenario key')
    return tuple(parts)


def set_path(data: Any, path: Tuple, value: Any, key: str) -> None:
    """Write value at path inside data (mappings created on the way)."""
    head, rest = path[0], path[1:]
    if head == '*':
        if not isinstance(data, list):
            raise CampaignSpecError(f'distributions.{key}: [*] needs a list')
        for i in range(len(data)):
            if rest:
                set_path(data[i], rest, value, key)
            else:
                data[i] = value
        return
    if isinstance(head, int):
        if not isinstance(data, list) or head >= len(data):
            raise CampaignSpecError(f'distributions.{key}: index [{head}] is not in the base '
                                    'scenario')
    elif not isinstance(data, dict):
        raise CampaignSpecError(f'distributions.{key}: {head!r} is not a mapping key here')
    if not rest:
        data[head] = value
        return
    if isinstance(head, str) and head not in data:
        data[head] = {}
    set_path(data[head], rest, value, key)


def _number(key: str, value: Any, minimum: float = -MAX_PARAMETER,
            maximum: float = MAX_PARAMETER, integer: bool = False) -> float:
    """Check a number within [minimum, maximum] (Python ints of any size too)."""
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if not isinstance(value, bool) and ok and (
            (isinstance(value, int) and minimum <= value <= maximum)
            or (isinstance(value, float) and np.isfinite(value)
                and minimum <= value <= maximum)):
        return value
    kind = 'an integer' if integer else 'a number'
    shown = repr(value) if len(repr(value)) <= 40 else f'a number of {len(repr(value))} digits'
    hint = (' (write exponents with a dot, 1.0e-9)'
            if isinstance(value, str) and 'e' in value.lower() else '')
    raise CampaignSpecError(f'{key}: must be {kind} within {minimum:g} .. {maximum:g}, '
                            f'got {shown}{hint}')


def _distribution(key: str, value: Any) -> Distribution:
    where = f'distributions.{key}'
    if not isinstance(value, Mapping) or not value:
        raise CampaignSpecError(f'{where}: must be a mapping like {{uniform: [lo, hi]}}')
    kinds = [k for k in value if k in DISTRIBUTIONS]
    extra = sorted(set(value) - set(DISTRIBUTIONS) - {'min', 'max'})
    if len(kinds) != 1 or extra:
        raise CampaignSpecError(f'{where}: give exactly one of {", ".join(DISTRIBUTIONS)} '
                                f'(and min/max for normal), got {sorted(value)}')
    kind = kinds[0]
    params = value[kind]
    if not isinstance(params, list) or not params:
        raise CampaignSpecError(f'{where}.{kind}: must be a list')
    if kind in ('uniform', 'normal'):
        if len(params) != 2:
            shape = 'lo, hi' if kind == 'uniform' else 'mean, std'
            raise CampaignSpecError(f'{where}.{kind}: must be [{shape}]')
        a = _number(f'{where}.{kind}[0]', params[0])
        b = _number(f'{where}.{kind}[1]', params[1], 0.0 if kind == 'normal' else -MAX_PARAMETER)
        if kind == 'uniform' and b < a:
            raise CampaignSpecError(f'{where}.uniform: lo must not exceed hi, got {params}')
        params = (float(a), float(b))
    else:
        if len(params) > MAX_CHOICES:
            raise CampaignSpecError(f'{where}.choice: at most {MAX_CHOICES} values')
        for i, c in enumerate(params):
            if isinstance(c, (list, dict)) or c is None:
                raise CampaignSpecError(f'{where}.choice[{i}]: must be a scalar (number, '
                                        f'string or boolean), got {type(c).__name__}')
            if isinstance(c, (int, float)) and not isinstance(c, bool):
                _number(f'{where}.choice[{i}]', c)
        params = tuple(params)
    if ('min' in value or 'max' in value) and kind != 'normal':
        raise CampaignSpecError(f'{where}: min/max only apply to normal')
    lower = float(_number(f'{where}.min', value['min'])) if 'min' in value else -np.inf
    upper = float(_number(f'{where}.max', value['max'])) if 'max' in value else np.inf
    paths = tuple(parse_path(p) for p in key.split(','))
    return Distribution(key=key, paths=paths, kind=kind, params=params, lower=lower,
                        upper=upper)


def parse_spec(data: Any, base_dir: Union[str, Path] = '.') -> CampaignSpec:
    """Validate a spec mapping (as loaded from YAML); CampaignSpecError names the key."""
    if not isinstance(data, Mapping):
        raise CampaignSpecError('spec: must be a mapping of keys')
    unknown = sorted(set(map(str, data)) - set(SPEC_KEYS))
    if unknown:
        raise CampaignSpecError(f'unknown key(s) {", ".join(unknown)}; allowed: '
                                f'{", ".join(SPEC_KEYS)}')
    if ('base' in data) == ('base_file' in data):
        raise CampaignSpecError('base: give exactly one of base (a scenario) and base_file')
    if 'base_file' in data:
        path = Path(base_dir) / str(data['base_file'])
        try:
            base = read_yaml(path)
        except YamlInputError as exc:
            raise CampaignSpecError(f'base_file: {exc}') from None
    else:
        base = data['base']
    try:
        parse_scenario(base)
    except ScenarioError as exc:
        raise CampaignSpecError(f'base: {exc}') from exc
    for key in ('runs', 'seed'):
        if key not in data:
            raise CampaignSpecError(f'missing key {key}')
    runs = int(_number('runs', data['runs'], 1, MAX_RUNS, integer=True))
    seed = int(_number('seed', data['seed'], 0, MAX_SPEC_SEED, integer=True))
    tolerance = float(_number('tolerance', data.get('tolerance', 0.05), 0.0, MAX_TOLERANCE_M))
    metrics_start = float(_number('metrics_start', data.get('metrics_start', 3.0), 0.0,
                                  MAX_DURATION_S))
    batch_size = int(_number('batch_size', data.get('batch_size', 250), 1, MAX_BATCH_SIZE,
                             integer=True))
    dists = data.get('distributions', {})
    if not isinstance(dists, Mapping):
        raise CampaignSpecError('distributions: must be a mapping of path: distribution')
    distributions = tuple(_distribution(str(k), v) for k, v in sorted(dists.items()))
    spec = CampaignSpec(base=copy.deepcopy(dict(base)), runs=runs, seed=seed,
                        tolerance=tolerance, metrics_start=metrics_start,
                        batch_size=batch_size, distributions=distributions, digest='')
    # Every path must exist and the first draw must be a valid scenario.
    draw_scenario(spec, 0)
    digest = hashlib.sha256(json.dumps(
        {'base': spec.base, 'seed': seed, 'metrics_start': metrics_start,
         'distributions': {str(k): v for k, v in dists.items()}},
        sort_keys=True, default=str).encode()).hexdigest()[:16]
    return dataclasses.replace(spec, digest=digest)


def load_spec(path: Union[str, Path]) -> CampaignSpec:
    """Read and validate a spec file."""
    path = Path(path)
    try:
        data = read_yaml(path)
    except YamlInputError as exc:
        raise CampaignSpecError(str(exc)) from None
    return parse_spec(data, path.parent)


def draw_values(spec: CampaignSpec, draw_id: int) -> Tuple[Dict[str, Any], int]:
    """Return the sampled values of a draw by distribution key, and its run seed."""
    rng = np.random.default_rng([spec.seed, draw_id])
    values = {d.key: d.draw(rng) for d in spec.distributions}
    return values, int(rng.integers(MAX_SEED))


def draw_scenario(spec: CampaignSpec, draw_id: int) -> Tuple[dict, Dict[str, Any], int]:
    """Return (scenario mapping, sampled values, run seed) of one draw; validated."""
    values, run_seed = draw_values(spec, draw_id)
    data = copy.deepcopy(spec.base)
    for dist in spec.distributions:
        for path in dist.paths:
            set_path(data, path, values[dist.key], dist.key)
    for section in SEEDED_SECTIONS:
        if isinstance(data.get(section), dict):
            data[section]['seed'] = run_seed
    rotorpy = data.get('rotorpy')
    if isinstance(rotorpy, dict):
        # RotorPy's random models (sensors, Dryden gusts, random ladders) get the draw's seed.
        wind = rotorpy.get('wind')
        seeded = [spec for name, spec in wind.items() if name in ('dryden', 'ladder')] \
            if isinstance(wind, dict) else []
        for section in [rotorpy.get('sensors')] + seeded:
            if isinstance(section, dict):
                section['seed'] = run_seed
    try:
        parse_scenario(data)
    except ScenarioError as exc:
        raise CampaignSpecError(f'draw {draw_id}: the sampled scenario is invalid: {exc} '
                                f'(values {values})') from exc
    return data, values, run_seed


def run_task(draws: Sequence[Tuple[int, int, dict]], metrics_start: float) -> List[dict]:
    """
    Run draws [(id, seed, scenario mapping)], each with adaptation on and off.

    Every run goes through the batch simulator (one pass per duration and
    rate), but a ``model: rotorpy`` run, which the batch does not vectorise, goes
    through the scalar ``simulate`` and ``scalar_metrics``.  Returns one row per
    run: id, seed, adaptation (1/0) and the metrics of ``core.batch``.
    """
    rows: List[dict] = []
    batch, batch_keys = [], []
    for draw_id, seed, data in draws:
        scenario = parse_scenario(data)
        for on in (True, False):
            run = dataclasses.replace(scenario, adaptation=on)
            if scenario.models.model in SCALAR_MODELS:
                row = dict(zip(('id', 'seed', 'adaptation'), (draw_id, seed, int(on))))
                row.update(scalar_metrics(simulate(run), run, metrics_start))
                rows.append(row)
                continue
            batch.append(BatchRun(run))
            batch_keys.append((draw_id, seed, int(on)))
    groups: Dict[Tuple, List[int]] = {}
    for i, run in enumerate(batch):
        groups.setdefault((run.scenario.duration, run.scenario.rate_hz), []).append(i)
    for members in groups.values():
        result = simulate_batch([batch[i] for i in members], metrics_start=metrics_start)
        for j, i in enumerate(members):
            row = dict(zip(('id', 'seed', 'adaptation'), batch_keys[i]))
            row.update({m: float(result.metrics[m][j]) for m in METRICS})
            rows.append(row)
    return rows


def summarise(rows: Sequence[Mapping], tolerance: float) -> Dict[str, Dict[str, float]]:
    """Success rate and p50/p95/p99/max of peak deviation and RMS error, per adaptation."""
    return summarise_arrays(*(np.array([r[k] for r in rows], float) for k in
                              ('adaptation', 'peak_deviation', 'rms_error', 'diverged')),
                            tolerance)


def summarise_arrays(adaptation: np.ndarray, peak_deviation: np.ndarray,
                     rms_error: np.ndarray, diverged: np.ndarray,
                     tolerance: float) -> Dict[str, Dict[str, float]]:
    """``summarise`` on columns (one element per run; adaptation 1/0, metrics in m)."""
    out = {}
    for on in (1, 0):
        sel = np.asarray(adaptation) == on
        peak = np.asarray(peak_deviation, float)[sel]
        rms = np.asarray(rms_error, float)[sel]
        bad = np.asarray(diverged, float)[sel] > 0.0
        n = peak.size
        peak = np.where(bad | ~np.isfinite(peak), np.inf, peak)
        rms = np.where(bad | ~np.isfinite(rms), np.inf, rms)
        stats = {'runs': float(n),
                 'success_rate': float(np.mean(peak <= tolerance)) if n else float('nan'),
                 'diverged': float(np.sum(bad))}
        for name, arr in (('peak_deviation', peak), ('rms_error', rms)):
            for q in (50, 95, 99):
                stats[f'{name}_p{q}'] = float(np.percentile(arr, q)) if n else float('nan')
            stats[f'{name}_max'] = float(np.max(arr)) if n else float('nan')
        out['on' if on else 'off'] = stats
    return out


def run_draws(spec: CampaignSpec, draw_ids: Sequence[int]) -> List[dict]:
    """
    Draw and run the given draws of a spec (in a worker): ``run_task``'s rows plus the values.

    The draws are made here, not by the caller, so a campaign never holds more
    draws than its tasks in flight.
    """
    draws, values = [], {}
    for i in draw_ids:
        data, vals, seed = draw_scenario(spec, int(i))
        draws.append((int(i), seed, data))
        values[int(i)] = vals
    rows = run_task(draws, spec.metrics_start)
    for r in rows:
        r.update(values[r['id']])
    return rows


def spec_record(spec: CampaignSpec) -> Dict[str, Any]:
    """Every setting of a spec that decides its table (JSON types), to compare on resume."""
    return json.loads(json.dumps({
        'base': spec.base, 'runs': spec.runs, 'seed': spec.seed, 'tolerance': spec.tolerance,
        'metrics_start': spec.metrics_start,
        'distributions': {d.key: {'kind': d.kind, 'params': list(d.params),
                                  'min': d.lower, 'max': d.upper}
                          for d in spec.distributions}}, default=str))


def record_changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> List[str]:
    """List the settings that differ between two spec records ('key: old -> new', short)."""
    changes = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict) and key != 'base':
                changes += [f'{key}.{c}' for c in record_changes(a, b)]
            elif key == 'base' or len(repr(a)) + len(repr(b)) > 60:
                changes.append(f'{key} changed')
            else:
                changes.append(f'{key}: {a!r} -> {b!r}')
    return changes


def code_version() -> str:
    """Digest of the ROS-free core's sources: what computes a campaign's numbers."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob('*.py')):
        digest.update(path.name.encode() + b'\0' + path.read_bytes())
    return digest.hexdigest()[:16]
