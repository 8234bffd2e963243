"""
Monte Carlo campaign on Dask: ``campaign SPEC.yaml --out DIR [--workers N] [--scheduler URL]``.

Every draw of the spec (``core.campaign``) runs with adaptation on and off.
Work goes out in tasks of ``batch_size`` draws, each one pass of the
vectorised simulator, to a dask.distributed LocalCluster of ``--workers``
processes (default: the CPU count) or to an existing cluster
(``--scheduler tcp://HOST:PORT``).  A progress bar shows runs done, rate and
ETA.  DIR receives:

- ``runs.csv``: one row per run (id, seed, adaptation, sampled values, metrics,
  success), appended as tasks finish and sorted at the end;
- ``summary.md``: success rate within the tolerance and p50/p95/p99/max of
  peak deviation and RMS error, adaptation on vs off;
- ``cdf_peak_deviation.png`` and ``scatter_<key>.png`` per sampled quantity;
- ``worst/worst_<rank>_id<id>.yaml``: the 5 worst runs with adaptation on, as
  scenarios that ``simulate`` reproduces exactly;
- ``campaign.json``: the spec's digest, so a rerun into DIR resumes: draws
  whose two runs are in runs.csv (keyed by id and seed) are not run again.

A bad spec exits with code 2 and names the key; also ``python -m mrac_altitude campaign``.
"""

import argparse
import csv
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

import yaml

from ..core.batch import METRICS
from ..core.campaign import (CampaignSpec, CampaignSpecError, draw_scenario, load_spec,
                             run_task, summarise)

WORST_COUNT = 5


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface."""
    p = argparse.ArgumentParser(prog='campaign', description=__doc__.split('\n')[1])
    p.add_argument('spec', type=Path, help='campaign spec YAML')
    p.add_argument('--out', type=Path, required=True, help='output directory')
    p.add_argument('--workers', type=int, default=None,
                   help='local worker processes (default: CPU count)')
    p.add_argument('--scheduler', help='address of an existing Dask scheduler (tcp://HOST:PORT)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def columns(spec: CampaignSpec) -> List[str]:
    """Column order of runs.csv."""
    return (['id', 'seed', 'adaptation'] + [d.key for d in spec.distributions]
            + list(METRICS) + ['success'])


def _format(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_rows(path: Path, spec: CampaignSpec) -> List[dict]:
    """Complete rows of an existing runs.csv (a line cut by a kill is skipped)."""
    if not path.exists():
        return []
    cols = columns(spec)
    rows = []
    with path.open(newline='', encoding='utf-8') as fh:
        for rec in csv.DictReader(fh):
            if None in rec or any(rec.get(c) in (None, '') for c in cols):
                continue
            try:
                row = {'id': int(rec['id']), 'seed': int(rec['seed']),
                       'adaptation': int(rec['adaptation'])}
                for m in METRICS + ('success',):
                    row[m] = float(rec[m])
            except ValueError:
                continue
            for d in spec.distributions:
                row[d.key] = _parse_value(rec[d.key])
            rows.append(row)
    return rows


def _parse_value(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def append_rows(path: Path, spec: CampaignSpec, rows: Sequence[dict]) -> None:
    """Append rows to runs.csv (header first when new), flushed to disk."""
    cols = columns(spec)
    new = not path.exists() or path.stat().st_size == 0
    with path.open('a', newline='', encoding='utf-8') as fh:
        if not new:
            # A kill may have cut the last line: start on a fresh one.
            with path.open('rb') as rfh:
                rfh.seek(-1, os.SEEK_END)
                if rfh.read(1) != b'\n':
                    fh.write('\n')
        w = csv.writer(fh, lineterminator='\n')
        if new:
            w.writerow(cols)
        for r in rows:
            w.writerow([_format(r[c]) for c in cols])
        fh.flush()
        os.fsync(fh.fileno())


def write_sorted(path: Path, spec: CampaignSpec, rows: Sequence[dict]) -> None:
    """Rewrite runs.csv sorted by (id, adaptation on first)."""
    tmp = path.with_suffix('.csv.tmp')
    if tmp.exists():
        tmp.unlink()
    append_rows(tmp, spec, sorted(rows, key=lambda r: (r['id'], -r['adaptation'])))
    tmp.replace(path)


def _make_client(ns: argparse.Namespace):
    from distributed import Client, LocalCluster
    if ns.scheduler:
        return Client(ns.scheduler, timeout=60), None
    workers = ns.workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, host='127.0.0.1')
    return Client(cluster), cluster


def _tasks(spec: CampaignSpec, todo: Sequence[Tuple[int, int, dict]],
           workers: int) -> List[list]:
    """Split the draws into tasks of at most batch_size (and at least one per worker)."""
    size = max(1, min(spec.batch_size, math.ceil(len(todo) / max(1, workers))))
    return [list(todo[i:i + size]) for i in range(0, len(todo), size)]


def run_campaign(spec: CampaignSpec, out: Path, ns: argparse.Namespace) -> List[dict]:
    """Run every missing draw and return all rows (resumed ones included)."""
    out.mkdir(parents=True, exist_ok=True)
    marker = out / 'campaign.json'
    if marker.exists():
        old = json.loads(marker.read_text(encoding='utf-8'))
        if old.get('digest') != spec.digest:
            raise CampaignSpecError(f'--out {out} holds another campaign (digest '
                                    f'{old.get("digest")}, this spec {spec.digest}); '
                                    'use a new directory')
    marker.write_text(json.dumps({'digest': spec.digest, 'runs': spec.runs}), encoding='utf-8')
    table = out / 'runs.csv'
    rows = read_rows(table, spec)
    done: Dict[Tuple[int, int], int] = {}
    for r in rows:
        done[(r['id'], r['seed'])] = done.get((r['id'], r['seed']), 0) + 1
    todo, values = [], {}
    for i in range(spec.runs):
        data, vals, seed = draw_scenario(spec, i)
        values[i] = vals
        if done.get((i, seed), 0) < 2:
            todo.append((i, seed, data))
    keep = {(i, s) for i, s, _ in todo}
    rows = [r for r in rows if (r['id'], r['seed']) not in keep]
    if rows and todo:
        write_sorted(table, spec, rows)          # drop half-done draws before appending
    if todo:
        _execute(spec, table, todo, values, rows, ns)
    write_sorted(table, spec, rows)
    return rows


def _execute(spec, table, todo, values, rows, ns) -> None:
    from distributed import as_completed
    from tqdm import tqdm
    client, cluster = _make_client(ns)
    try:
        workers = max(1, len(client.scheduler_info().get('workers', {})) or (ns.workers or 1))
        tasks = _tasks(spec, todo, workers)
        futures = [client.submit(run_task, t, spec.metrics_start, pure=False) for t in tasks]
        bar = tqdm(total=2 * spec.runs, initial=len(rows), unit='run', disable=ns.no_progress,
                   dynamic_ncols=True, desc='campaign')
        for fut in as_completed(futures):
            new = fut.result()
            for r in new:
                r.update(values[r['id']])
                r['success'] = float(r['diverged'] == 0.0
                                     and r['peak_deviation'] <= spec.tolerance)
            append_rows(table, spec, new)
            rows.extend(new)
            bar.update(len(new))
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _mm(value: float) -> str:
    return 'inf' if not math.isfinite(value) else f'{1000.0 * value:.2f}'


def write_summary(spec: CampaignSpec, rows: Sequence[dict], out: Path, wall: float,
                  spec_path: Path) -> str:
    """Write summary.md and return its text."""
    s = summarise(rows, spec.tolerance)
    lines = [f'# Campaign `{spec_path.name}`', '',
             f'{spec.runs} draws x (adaptation on, off) = {len(rows)} runs, seed {spec.seed}, '
             f'digest {spec.digest}; wall time of this invocation {wall:.1f} s.', '',
             f'Metrics from t = {spec.metrics_start:g} s; success: no divergence and peak '
             f'deviation <= {1000 * spec.tolerance:g} mm.', '',
             '| | adaptation on | adaptation off |', '|---|---:|---:|',
             f"| success rate | {100 * s['on']['success_rate']:.1f} % | "
             f"{100 * s['off']['success_rate']:.1f} % |",
             f"| diverged runs | {s['on']['diverged']:.0f} | {s['off']['diverged']:.0f} |"]
    for name, label in (('peak_deviation', 'peak deviation'), ('rms_error', 'RMS error')):
        for q in ('p50', 'p95', 'p99', 'max'):
            lines.append(f"| {label} {q} (mm) | {_mm(s['on'][f'{name}_{q}'])} | "
                         f"{_mm(s['off'][f'{name}_{q}'])} |")
    lines += ['', 'Sampled:', '']
    for d in spec.distributions:
        lines.append(f'- `{d.key}`: {d.kind} {list(d.params)}')
    lines += ['', f'Worst {WORST_COUNT} runs with adaptation on: `worst/` (reproduce with '
              '`simulate worst/<file>.yaml --csv out.csv`).', '']
    text = '\n'.join(lines)
    (out / 'summary.md').write_text(text, encoding='utf-8')
    return text


def write_worst(spec: CampaignSpec, rows: Sequence[dict], out: Path) -> List[Path]:
    """Write the worst runs (adaptation on, by peak deviation) as scenario YAML files."""
    folder = out / 'worst'
    folder.mkdir(exist_ok=True)
    for old in folder.glob('worst_*.yaml'):
        old.unlink()
    on = [r for r in rows if r['adaptation'] == 1]

    def badness(r):
        peak = r['peak_deviation']
        return math.inf if r['diverged'] or not math.isfinite(peak) else peak
    paths = []
    for rank, r in enumerate(sorted(on, key=badness, reverse=True)[:WORST_COUNT], 1):
        data, vals, seed = draw_scenario(spec, r['id'])
        data['adaptation'] = True
        path = folder / f'worst_{rank}_id{r["id"]}.yaml'
        header = (f'# campaign draw {r["id"]} (seed {seed}), adaptation on: peak deviation '
                  f'{r["peak_deviation"]!r} m, RMS error {r["rms_error"]!r} m\n'
                  f'# sampled: {json.dumps(vals)}\n')
        path.write_text(header + yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
        paths.append(path)
    return paths


def write_figures(spec: CampaignSpec, rows: Sequence[dict], out: Path) -> None:
    """CDF of peak deviation on vs off, and scatter plots against the sampled values."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    on = [r for r in rows if r['adaptation'] == 1]
    off = [r for r in rows if r['adaptation'] == 0]

    def peaks(sel):
        return np.array([r['peak_deviation'] if not r['diverged'] else np.inf for r in sel])
    fig, ax = plt.subplots(figsize=(6, 4))
    for sel, label in ((on, 'adaptation on'), (off, 'adaptation off')):
        p = np.sort(1000.0 * peaks(sel))
        ax.step(p, np.arange(1, p.size + 1) / max(1, p.size), where='post', label=label)
    ax.axvline(1000.0 * spec.tolerance, color='k', ls=':', label='tolerance')
    ax.set_xscale('log')
    ax.set_xlabel('peak |altitude - setpoint| (mm)')
    ax.set_ylabel('share of runs')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'cdf_peak_deviation.png', dpi=120)
    plt.close(fig)
    for d in spec.distributions:
        fig, ax = plt.subplots(figsize=(6, 4))
        for sel, label, mark in ((on, 'on', 'o'), (off, 'off', 'x')):
            xs = [r[d.key] for r in sel]
            if d.kind == 'choice':
                cats = [str(c) for c in d.params]
                xs = [cats.index(str(x)) + (0.15 if label == 'off' else -0.15) for x in xs]
            ax.scatter(xs, 1000.0 * peaks(sel), s=6, marker=mark, alpha=0.5,
                       label=f'adaptation {label}')
        if d.kind == 'choice':
            ax.set_xticks(range(len(d.params)))
            ax.set_xticklabels([str(c) for c in d.params])
        ax.set_yscale('log')
        ax.set_xlabel(d.key)
        ax.set_ylabel('peak deviation (mm)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        safe = ''.join(c if c.isalnum() else '_' for c in d.key)
        fig.savefig(out / f'scatter_{safe}.png', dpi=120)
        plt.close(fig)


def main(args: Optional[List[str]] = None) -> int:
    """Run a campaign; returns the exit code (2: bad spec)."""
    ns = build_parser().parse_args(args)
    if ns.workers is not None and ns.workers < 1:
        print('campaign: error: --workers must be >= 1', file=sys.stderr)
        return 2
    try:
        spec = load_spec(ns.spec)
    except CampaignSpecError as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        rows = run_campaign(spec, ns.out, ns)
    except CampaignSpecError as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    text = write_summary(spec, rows, ns.out, wall, ns.spec)
    write_worst(spec, rows, ns.out)
    write_figures(spec, rows, ns.out)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
