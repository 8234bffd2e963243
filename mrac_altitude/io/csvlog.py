"""The simulator's CSV format (ENU, SI): write and read per-sample columns."""

import csv
from pathlib import Path
from typing import Dict, Mapping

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
    """Read a flight CSV into columns; CsvFormatError if required columns are missing."""
    path = Path(path)
    try:
        with path.open(newline='', encoding='utf-8') as fh:
            header = next(csv.reader(fh), None)
    except (OSError, UnicodeDecodeError) as exc:
        raise CsvFormatError(f'{path}: cannot be read: {exc}') from exc
    if not header:
        raise CsvFormatError(f'{path}: empty file')
    header = [h.strip() for h in header]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise CsvFormatError(f'{path}: missing column(s) {", ".join(missing)}; '
                             f'has {", ".join(header)}')
    try:
        data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    except ValueError as exc:
        raise CsvFormatError(f'{path}: not numeric: {exc}') from exc
    if data.shape[1] != len(header):
        raise CsvFormatError(f'{path}: {data.shape[1]} values per row, header has '
                             f'{len(header)}')
    return {name: data[:, i] for i, name in enumerate(header)}
