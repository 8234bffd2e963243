"""The simulator's CSV format (ENU, SI): write and read per-sample columns."""

import csv
from pathlib import Path
from typing import Dict, Mapping
import warnings

import numpy as np

CSV_COLUMNS = ('t', 'altitude', 'vertical_speed', 'ref_altitude', 'ref_vertical_speed',
               'thrust_baseline', 'thrust_adaptive', 'mass', 'disturbance', 'setpoint')
"""The simulator CSV's required columns, in order (ENU, SI); further columns may follow."""


class CsvFormatError(ValueError):
    """A CSV that is not a flight log of this package."""


def write_csv(cols: Mapping[str, np.ndarray], path: Path) -> Path:
    """Write columns (CSV_COLUMNS first, then any others) with a header row."""
    names = list(CSV_COLUMNS) + [k for k in cols if k not in CSV_COLUMNS]
    data = np.column_stack([np.asarray(cols[n], float) for n in names])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=',', header=','.join(names), comments='', fmt='%.10g')
    return path


def read_csv(path: Path) -> Dict[str, np.ndarray]:
    """
    Read a flight CSV into columns.

    CsvFormatError if a required column is missing, a column name repeats, a
    value is not numeric, a required column holds NaN or inf, or t does not
    increase; the message names the row (row 1 is the header).
    """
    path = Path(path)
    try:
        with path.open(newline='', encoding='utf-8') as fh:
            header = next(csv.reader(fh), None)
    except (OSError, UnicodeDecodeError) as exc:
        raise CsvFormatError(f'{path}: cannot be read: {exc}') from exc
    if not header:
        raise CsvFormatError(f'{path}: empty file')
    header = [h.strip() for h in header]
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise CsvFormatError(f'{path}: column name(s) {", ".join(repeated)} appear more '
                             'than once')
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise CsvFormatError(f'{path}: missing column(s) {", ".join(missing)}; '
                             f'has {", ".join(header)}')
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)     # "empty input file"
            data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2, encoding='utf-8')
    except (ValueError, UnicodeDecodeError) as exc:
        raise CsvFormatError(f'{path}: not numeric: {exc}') from exc
    if data.size == 0:
        raise CsvFormatError(f'{path}: no data rows')
    if data.shape[1] != len(header):
        raise CsvFormatError(f'{path}: {data.shape[1]} values per row, header has '
                             f'{len(header)}')
    cols = {name: data[:, i] for i, name in enumerate(header)}
    for name in CSV_COLUMNS:
        bad = np.nonzero(~np.isfinite(cols[name]))[0]
        if bad.size:
            raise CsvFormatError(f'{path}: row {bad[0] + 2} has a non-finite {name} '
                                 f'({bad.size} such row(s))')
    if np.any(np.diff(cols['t']) <= 0.0):
        row = int(np.nonzero(np.diff(cols['t']) <= 0.0)[0][0]) + 3
        raise CsvFormatError(f'{path}: t must increase, but does not at row {row}')
    return cols
