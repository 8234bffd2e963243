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
from array import array
import csv
import io
import itertools
import json
import math
import os
from pathlib import Path
import re
import socket
import sys
import time
from typing import Iterator, List, Optional, Sequence

import numpy as np
import yaml

from ..core.batch import METRICS
from ..core.campaign import (CampaignSpec, CampaignSpecError, code_version, draw_scenario,
                             load_spec, record_changes, run_draws, spec_record,
                             summarise_arrays)
from ..io.bag_writer import write_atomically
from ..io.outputs import (check_output_dir, claim, open_output_dir, OutputError, staged_file,
                          StagedOutput)

WORST_COUNT = 5
SCHEDULER_TIMEOUT_S = 5.0
"""How long --scheduler may take to answer before the campaign gives up (s)."""
IN_FLIGHT_PER_WORKER = 2
"""Tasks submitted per worker at a time: the draws a campaign holds are this x batch_size."""
SCATTER_POINTS = 20_000
"""Most points per series of a figure."""
MAX_WORKERS = 1024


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


class Table:
    """
    The complete rows of a runs.csv, as columns (numpy arrays) and line offsets.

    Holds 8 bytes per value (id, seed, line offset, each metric, each sampled
    key; a choice as its index), about 100 bytes per run, never the rows
    themselves; a line cut by a kill, a foreign line, a repeated run or a
    draw at or beyond ``spec.runs`` is skipped.
    """

    def __init__(self, path: Path, spec: CampaignSpec) -> None:
        """Read ``path`` (missing: empty); CampaignSpecError if it is not our table."""
        cols = columns(spec)
        text = io.StringIO()
        csv.writer(text, lineterminator='\n').writerow(cols)
        self.header = text.getvalue()
        """The header line, as csv writes it (with its newline)."""
        self.skipped = 0
        store = {'ids': array('q'), 'adaptation': array('b'), 'offsets': array('q'),
                 'seeds': array('q')}
        store.update({m: array('d') for m in METRICS})
        store.update({d.key: array('d') for d in spec.distributions})
        if path.exists():
            try:
                self._read(path, spec, cols, store)
            except UnicodeDecodeError as exc:
                raise CampaignSpecError(f'{path}: not UTF-8 text (byte {exc.start}); not a '
                                        'table of this tool') from None
        arrays = {k: np.frombuffer(v, dtype=v.typecode) if len(v) else
                  np.zeros(0, dtype=v.typecode) for k, v in store.items()}
        # a run that appears twice: the first one counts
        key = 2 * arrays['ids'] + arrays['adaptation']
        first = np.sort(np.unique(key, return_index=True)[1])
        if first.size < key.size:
            self.skipped += key.size - first.size
            arrays = {k: v[first] for k, v in arrays.items()}
        self.ids = arrays['ids']
        self.adaptation = arrays['adaptation']
        self.offsets = arrays['offsets']
        self.seeds = arrays['seeds']
        self.metrics = {m: arrays[m] for m in METRICS}
        self.values = {d.key: arrays[d.key] for d in spec.distributions}
        """Sampled value per run by key; for a choice the index into its values."""

    def _read(self, path: Path, spec: CampaignSpec, cols: List[str], store: dict) -> None:
        choices = [{_parse_value(_format(c)): float(i) for i, c in enumerate(d.params)}
                   if d.kind == 'choice' else None for d in spec.distributions]
        at = {c: i for i, c in enumerate(cols)}
        metric_at = [at[m] for m in METRICS]
        value_at = [at[d.key] for d in spec.distributions]
        targets = ([store['ids'], store['adaptation'], store['seeds']]
                   + [store[m] for m in METRICS] + [store[d.key] for d in spec.distributions])
        with path.open('rb') as fh:
            head = fh.readline()
            if next(csv.reader([head.decode('utf-8')]), []) != cols:
                raise CampaignSpecError(f'{path}: its header is not the columns of this spec; '
                                        'not a table of this campaign')
            offset = len(head)
            for line in fh:
                start, offset = offset, offset + len(line)
                text = line.decode('utf-8')
                rec = (next(csv.reader([text]), []) if '"' in text
                       else text.rstrip('\r\n').split(','))
                row = (self._parse(rec, at, metric_at, value_at, choices, spec.runs)
                       if len(rec) == len(cols) and line.endswith(b'\n') else None)
                if row is None:
                    self.skipped += 1
                    continue
                for target, value in zip(targets, row):
                    target.append(value)
                store['offsets'].append(start)

    @staticmethod
    def _parse(rec, at, metric_at, value_at, choices, runs):
        """(id, adaptation, seed, metrics..., values...) of one line, None if not ours."""
        try:
            draw, on, seed = int(rec[at['id']]), int(rec[at['adaptation']]), int(rec[at['seed']])
            row = [draw, on, seed] + [float(rec[i]) for i in metric_at]
            row += [float(rec[i]) if c is None else c.get(_parse_value(rec[i]), math.nan)
                    for i, c in zip(value_at, choices)]
        except ValueError:
            return None
        if not 0 <= draw < runs or on not in (0, 1) or not 0 <= seed < 2 ** 63:
            return None
        return row

    def complete(self, runs: int) -> np.ndarray:
        """Boolean per draw id: both runs (on and off) are in the table."""
        count = np.zeros(runs, np.int8)
        np.add.at(count, self.ids, 1)
        return count == 2

    def __len__(self) -> int:
        """Return the number of rows."""
        return int(self.ids.size)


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


def rewrite_table(path: Path, table: Table, keep: np.ndarray) -> None:
    """Rewrite runs.csv with the rows ``keep`` selects, sorted by (id, adaptation on first)."""
    if not path.exists():
        return
    order = np.lexsort((-table.adaptation.astype(int), table.ids))
    order = order[keep[order]]
    with staged_file(path) as tmp:
        with path.open('rb') as src, tmp.open('wb') as dst:
            dst.write(table.header.encode())
            for k in order:
                src.seek(int(table.offsets[k]))
                dst.write(src.readline())
            dst.flush()
            os.fsync(dst.fileno())


def _make_client(ns: argparse.Namespace):
    from distributed import Client, LocalCluster
    if ns.scheduler:
        _probe(ns.scheduler)
        try:
            return Client(ns.scheduler, timeout=SCHEDULER_TIMEOUT_S), None
        except (OSError, TimeoutError) as exc:
            raise CampaignRunError(f'--scheduler {ns.scheduler}: no Dask scheduler answered '
                                   f'within {SCHEDULER_TIMEOUT_S:g} s ({type(exc).__name__})')
        except (ValueError, TypeError) as exc:
            raise CampaignRunError(f'--scheduler {ns.scheduler!r}: not a scheduler address '
                                   f'(tcp://HOST:PORT): {str(exc).splitlines()[0]}', 2)
        except Exception as exc:  # noqa: B902 - whatever answers there, it is not dask
            text = (str(exc).splitlines() or [''])[0][:100]
            raise CampaignRunError(f'--scheduler {ns.scheduler}: what answers there is not '
                                   f'a Dask scheduler ({type(exc).__name__}: {text})')
    workers = ns.workers or os.cpu_count() or 1
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, host='127.0.0.1')
    except Exception as exc:  # noqa: B902 - distributed raises several types here
        raise CampaignRunError(f'could not start a local Dask cluster of {workers} workers '
                               f'({type(exc).__name__}: {str(exc)[:100]})') from None
    return Client(cluster), cluster


def _probe(address: str) -> None:
    """Fail fast (CampaignRunError) when nothing listens at a tcp:// scheduler address."""
    match = re.fullmatch(r'tcp://\[?([^\]\s/]+?)\]?:(\d{1,5})/?', address.strip())
    if match is None:
        return              # another protocol or spelling: distributed judges it
    try:
        socket.create_connection((match.group(1), int(match.group(2))),
                                 timeout=SCHEDULER_TIMEOUT_S).close()
    except (OSError, ValueError, OverflowError) as exc:
        raise CampaignRunError(f'--scheduler {address}: no Dask scheduler there '
                               f'({getattr(exc, "strerror", None) or exc})') from None


class CampaignRunError(Exception):
    """A campaign that cannot run (no scheduler, bad --out): one line and an exit code."""

    def __init__(self, message: str, code: int = 1) -> None:
        """Keep the message and the exit code."""
        super().__init__(message)
        self.code = code


def _task_ids(complete: np.ndarray, size: int) -> Iterator[np.ndarray]:
    """Yield the ids of the draws to run (not complete), in tasks of ``size``."""
    block = max(size, 1 << 16)
    pending = np.zeros(0, np.int64)
    for start in range(0, complete.size, block):
        pending = np.concatenate([pending, start + np.nonzero(~complete[start:start + block])[0]])
        while pending.size >= size:
            yield pending[:size]
            pending = pending[size:]
    if pending.size:
        yield pending


def check_campaign(spec: CampaignSpec, out: Path) -> dict:
    """
    Check --out (the io/outputs.py rule) and, on resume, that it holds this campaign.

    Refuses (CampaignRunError, code 2) a directory with foreign files, an
    unreadable campaign.json, or one written for another spec, seed or code
    version, saying what changed.  Writes nothing; returns campaign.json's record.
    """
    try:
        check_output_dir(out)
    except OutputError as exc:
        raise CampaignRunError(f'--out {exc}', 2) from None
    record = {'format': 'mrac_altitude/campaign', 'version': 2, 'digest': spec.digest,
              'code': code_version(), 'spec': spec_record(spec)}
    state = out / 'campaign.json'
    if state.exists():
        try:
            old = json.loads(state.read_text(encoding='utf-8'))
            if not isinstance(old, dict):
                raise ValueError('not a JSON object')
        except (OSError, ValueError) as exc:       # UnicodeDecodeError is a ValueError
            raise CampaignRunError(f'--out {out}: its campaign.json is unreadable '
                                   f'({str(exc).splitlines()[0][:80]}); use a new directory',
                                   2) from None
        changes = []
        if old.get('spec') != record['spec']:
            changes = (record_changes(old['spec'], record['spec'])
                       if isinstance(old.get('spec'), dict) else ['spec'])
        if old.get('code') != record['code']:
            changes.append(f'code version {old.get("code")} -> {record["code"]}')
        if changes:
            raise CampaignRunError(
                f'--out {out} holds a campaign that differs from this one '
                f'({"; ".join(changes)}); its runs cannot be mixed with these: use a new '
                'directory, or the same spec and code', 2)
    return record


def open_campaign(out: Path, record: dict) -> None:
    """Create (or reuse) the checked --out with its marker and campaign.json."""
    state = out / 'campaign.json'
    try:
        open_output_dir(out)
        claim(out, 'campaign.json', 'runs.csv')
        write_atomically(state, json.dumps(record, sort_keys=True) + '\n')
    except OSError as exc:
        raise CampaignRunError(f'cannot write {out}: {exc.strerror or exc}') from None


def run_campaign(spec: CampaignSpec, out: Path, ns: argparse.Namespace) -> Table:
    """Run every missing draw into out/runs.csv; returns the complete, sorted table."""
    record = check_campaign(spec, out)
    path = out / 'runs.csv'
    if path.exists():
        print(f'campaign: reading {path} ({path.stat().st_size} bytes) to resume',
              file=sys.stderr, flush=True)
    table = Table(path, spec)
    complete = table.complete(spec.runs)
    if table.skipped or not np.all(complete[table.ids]):
        # half-done draws and cut lines out before appending
        rewrite_table(path, table, complete[table.ids])
        table = Table(path, spec)
    done = int(complete.sum())
    del table           # during the run: 1 byte per draw and the tasks in flight
    print(f'campaign: {spec.runs} draws, {done} already in {path}, '
          f'{spec.runs - done} to run', file=sys.stderr, flush=True)
    if done < spec.runs:
        client, cluster = _make_client(ns)      # before anything is written
        try:
            open_campaign(out, record)
            _execute(spec, path, complete, 2 * done, ns, client)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        open_campaign(out, record)
    table = Table(path, spec)
    rewrite_table(path, table, np.ones(len(table), bool))
    return Table(path, spec)


def _execute(spec: CampaignSpec, path: Path, complete: np.ndarray, done: int,
             ns: argparse.Namespace, client) -> None:
    from distributed import as_completed
    from tqdm import tqdm
    workers = max(1, len(client.scheduler_info().get('workers', {})) or (ns.workers or 1))
    todo = int(complete.size - complete.sum())
    size = max(1, min(spec.batch_size, math.ceil(todo / workers)))
    tasks = _task_ids(complete, size)
    spec_future = client.scatter(spec, broadcast=True)
    pending = as_completed()
    for ids in itertools.islice(tasks, IN_FLIGHT_PER_WORKER * workers):
        pending.add(client.submit(run_draws, spec_future, ids, pure=False))
    bar = tqdm(total=2 * spec.runs, initial=done, unit='run', disable=ns.no_progress,
               dynamic_ncols=True, desc='campaign')
    for fut in pending:
        try:
            new = fut.result()
        except Exception as exc:  # noqa: B902 - a task's own error, or a lost worker
            raise CampaignRunError(f'a task failed ({type(exc).__name__}: '
                                   f'{(str(exc).splitlines() or [""])[0][:100]}); the runs '
                                   f'done so far are in {path}: a rerun resumes') from None
        for ids in itertools.islice(tasks, 1):
            pending.add(client.submit(run_draws, spec_future, ids, pure=False))
        for r in new:
            r['success'] = float(r['diverged'] == 0.0
                                 and r['peak_deviation'] <= spec.tolerance)
        append_rows(path, spec, new)
        bar.update(len(new))
    bar.close()


def _mm(value: float) -> str:
    return 'inf' if not math.isfinite(value) else f'{1000.0 * value:.2f}'


def write_summary(spec: CampaignSpec, table: Table, out: Path, wall: float,
                  spec_path: Path) -> str:
    """Write summary.md into ``out`` (a staged directory) and return its text."""
    m = table.metrics
    s = summarise_arrays(table.adaptation, m['peak_deviation'], m['rms_error'],
                         m['diverged'], spec.tolerance)
    lines = [f'# Campaign `{spec_path.name}`', '',
             f'{spec.runs} draws x (adaptation on, off) = {len(table)} runs, seed {spec.seed}, '
             f'digest {spec.digest}, code {code_version()}; wall time of this invocation '
             f'{wall:.1f} s.', '',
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


def _peaks(table: Table) -> np.ndarray:
    """Peak deviation per run (m), inf for a diverged run."""
    m = table.metrics
    bad = (m['diverged'] > 0.0) | ~np.isfinite(m['peak_deviation'])
    return np.where(bad, np.inf, m['peak_deviation'])


def write_worst(spec: CampaignSpec, table: Table, out: Path) -> List[Path]:
    """Write the worst runs (adaptation on, by peak deviation) as scenario YAML files."""
    folder = out / 'worst'
    folder.mkdir(exist_ok=True)
    on = np.nonzero(table.adaptation == 1)[0]
    peaks = _peaks(table)[on]
    # worst first; ties (e.g. several diverged runs) by draw id
    order = on[np.lexsort((table.ids[on], -peaks))][:WORST_COUNT]
    paths = []
    for rank, k in enumerate(order, 1):
        draw = int(table.ids[k])
        data, vals, seed = draw_scenario(spec, draw)
        data['adaptation'] = True
        path = folder / f'worst_{rank}_id{draw}.yaml'
        header = (f'# campaign draw {draw} (seed {seed}), adaptation on: peak deviation '
                  f'{float(table.metrics["peak_deviation"][k])!r} m, RMS error '
                  f'{float(table.metrics["rms_error"][k])!r} m\n'
                  f'# sampled: {json.dumps(vals)}\n')
        path.write_text(header + yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
        paths.append(path)
    return paths


def _thin(index: np.ndarray) -> np.ndarray:
    """At most SCATTER_POINTS evenly spread elements (a figure of millions shows no more)."""
    step = max(1, math.ceil(index.size / SCATTER_POINTS))
    return index[::step]


def _log_axis(ax, axis: str, values: np.ndarray) -> None:
    """Log scale when there is a finite positive value to show (else linear, labelled)."""
    shown = values[np.isfinite(values) & (values > 0.0)]
    if shown.size:
        (ax.set_xscale if axis == 'x' else ax.set_yscale)('log')
    else:
        ax.text(0.5, 0.5, 'no finite peak deviation (every run diverged)',
                transform=ax.transAxes, ha='center')


def write_figures(spec: CampaignSpec, table: Table, out: Path) -> List[str]:
    """CDF of peak deviation on vs off, and scatter plots against the sampled values."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    peaks = 1000.0 * _peaks(table)
    on = np.nonzero(table.adaptation == 1)[0]
    off = np.nonzero(table.adaptation == 0)[0]
    names = ['cdf_peak_deviation.png']
    fig, ax = plt.subplots(figsize=(6, 4))
    for sel, label in ((on, 'adaptation on'), (off, 'adaptation off')):
        p = np.sort(peaks[sel])
        share = np.arange(1, p.size + 1) / max(1, p.size)
        keep = _thin(np.arange(p.size))
        finite = np.isfinite(p[keep])
        ax.step(p[keep][finite], share[keep][finite], where='post', label=label)
    ax.axvline(1000.0 * spec.tolerance, color='k', ls=':', label='tolerance')
    _log_axis(ax, 'x', peaks)
    ax.set_xlabel('peak |altitude - setpoint| (mm)')
    ax.set_ylabel('share of runs')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / names[0], dpi=120)
    plt.close(fig)
    for d in spec.distributions:
        fig, ax = plt.subplots(figsize=(6, 4))
        values = table.values[d.key]
        cats = [str(c) for c in d.params] if d.kind == 'choice' else []
        for sel, label, mark in ((on, 'on', 'o'), (off, 'off', 'x')):
            sel = _thin(sel)
            xs = values[sel]
            if d.kind == 'choice':
                xs = xs + (0.15 if label == 'off' else -0.15)
            ys = peaks[sel]
            finite = np.isfinite(ys)
            ax.scatter(np.asarray(xs, float)[finite], ys[finite], s=6, marker=mark,
                       alpha=0.5, label=f'adaptation {label}')
        if d.kind == 'choice':
            ax.set_xticks(range(len(d.params)))
            ax.set_xticklabels(cats)
        _log_axis(ax, 'y', peaks)
        ax.set_xlabel(d.key)
        ax.set_ylabel('peak deviation (mm)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        safe = ''.join(c if c.isalnum() else '_' for c in d.key)
        names.append(f'scatter_{safe}.png')
        fig.savefig(out / names[-1], dpi=120)
        plt.close(fig)
    return names


def write_results(spec: CampaignSpec, table: Table, out: Path, wall: float,
                  spec_path: Path) -> str:
    """summary.md, worst/ and the figures, staged and moved into ``out`` together."""
    with StagedOutput(out) as stage:
        staged = stage.path
        text = write_summary(spec, table, staged, wall, spec_path)
        write_worst(spec, table, staged)
        names = write_figures(spec, table, staged)
        stage.claim('summary.md', 'worst', *names)
        stage.commit()
    return text


def main(args: Optional[List[str]] = None) -> int:
    """Run a campaign; returns the exit code (2: bad spec or --out, 1: could not run)."""
    ns = build_parser().parse_args(args)
    if ns.workers is not None and not 1 <= ns.workers <= MAX_WORKERS:
        print(f'campaign: error: --workers must be within 1..{MAX_WORKERS}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        spec = load_spec(ns.spec)
        table = run_campaign(spec, ns.out, ns)
        text = write_results(spec, table, ns.out, time.perf_counter() - t0, ns.spec)
    except CampaignSpecError as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    except CampaignRunError as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return exc.code
    except OutputError as exc:
        print(f'campaign: error: --out {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'campaign: error: could not write {exc.filename or ns.out}: '
              f'{exc.strerror or exc}', file=sys.stderr)
        return 1
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
