"""
Rebuild a readable bag from one whose recording was never closed.

    python -m mrac_altitude recover BAG [--out DIR]
    ros2 run mrac_altitude recover BAG [--out DIR]

MCAP: the summary and indexes are rebuilt from the chunks that are intact
(the last, incomplete chunk is what a crash loses).  SQLite3: metadata.yaml is
rebuilt from the database, as ``ros2 bag reindex`` does, on a copy.  The
original files are never modified: the new bag goes to DIR (new, empty or an
earlier recovered bag; built beside it and moved there when complete), by
default BAG_recovered beside BAG.  A damaged chunk (a bad length or CRC) is
skipped and the scan goes on at the next intact one.  Prints how many
messages were kept and lost, per topic, and the time range.  Exit code 0 when
recovered (or nothing to recover), 2 when BAG is no bag (with or without
--force) or holds nothing readable, 1 when the output cannot be written.
"""

import argparse
from pathlib import Path
import sys
from typing import List, Optional

from ..io.recovery import check_source, needs_recovery, recover_bag, RecoveryError


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of recover."""
    p = argparse.ArgumentParser(prog='recover', description=__doc__.split('\n')[1])
    p.add_argument('bag', type=Path, metavar='BAG',
                   help='crashed rosbag2 folder, .mcap or .db3 file (only read)')
    p.add_argument('--out', type=Path, metavar='DIR',
                   help='folder of the recovered bag (new; default: BAG_recovered beside BAG)')
    p.add_argument('--force', action='store_true',
                   help='rebuild even a bag that was closed cleanly')
    return p


def main(args: Optional[List[str]] = None) -> int:
    """Run recover; returns the exit code."""
    ns = build_parser().parse_args(args)
    try:
        check_source(ns.bag)            # not a bag at all: exit 2, with or without --force
    except RecoveryError as exc:
        print(f'recover: error: {exc}', file=sys.stderr)
        return exc.code
    reason = needs_recovery(ns.bag)
    if reason is None and not ns.force:
        print(f'recover: {ns.bag} was closed cleanly; nothing to recover '
              '(--force rebuilds it anyway)')
        return 0
    try:
        report = recover_bag(ns.bag, ns.out)
    except RecoveryError as exc:
        print(f'recover: error: {exc}', file=sys.stderr)
        return exc.code
    if reason:
        print(f'{ns.bag}: {reason}')
    print(report.text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
