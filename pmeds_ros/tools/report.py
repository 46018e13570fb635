"""report: a bag of one car run -> PNG figures and a summary table beside the paper's numbers.

Usage: ``report <bag> [--out DIR] [--config params.yaml] [--namespace car1]``.  Writes
``<out>/*.png`` (gaps, gap against rpm, rpm, relative rpm, speed and acceleration, modes, EDW
forces and efficiency, as far as the bag carries the topics), ``summary.md``, ``summary.csv``
and ``summary.json``.  ``--out`` defaults to ``<bag>/../report``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

from pmeds_ros.params import load_params_file
from pmeds_ros.tools.bag_series import BagSeries, read_bag
from pmeds_ros.tools.report_figures import make_figures, save_figures
from pmeds_ros.tools.run_summary import Row, summarize, to_csv, to_json_dict, to_markdown


def load_config(path: str | None) -> dict[str, Any]:
    """Return the car's parameters (``/**``) from a params file; default: the prototype's."""
    if path is None:
        from pmeds_ros.tools.graph import config_dir
        default = config_dir() / 'prototype.yaml'
        return load_params_file(default) if default.is_file() else {}
    return load_params_file(path)


def write_report(bs: BagSeries, out_dir: Path, values: dict[str, Any]) -> tuple[dict, list[Row]]:
    """Write figures and summary files into ``out_dir``; return (figures, rows)."""
    figures = make_figures(bs, values)
    save_figures(figures, out_dir)
    rows = summarize(bs, values)
    title = f'Run summary: {bs.path}'
    (out_dir / 'summary.md').write_text(to_markdown(rows, title), encoding='utf-8')
    (out_dir / 'summary.csv').write_text(to_csv(rows), encoding='utf-8')
    (out_dir / 'summary.json').write_text(json.dumps(to_json_dict(rows), indent=2) + '\n',
                                          encoding='utf-8')
    return figures, rows


def main(argv: list[str] | None = None) -> int:
    """Write the report of one bag; exit 2 when the bag or config cannot be read."""
    p = argparse.ArgumentParser(prog='report', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='rosbag2 bag folder')
    p.add_argument('--out', default=None, help='output folder (default: <bag>/../report)')
    p.add_argument('--config', default=None, help='car params file (default: prototype)')
    p.add_argument('--namespace', default='', help='car namespace, when the bag holds several')
    args = p.parse_args(argv)
    try:
        values = load_config(args.config)
        bs = read_bag(args.bag, args.namespace)
    except (OSError, ValueError) as err:
        print(f'report: {err}', file=sys.stderr)
        return 2
    out_dir = Path(args.out) if args.out else Path(args.bag).resolve().parent / 'report'
    out_dir.mkdir(parents=True, exist_ok=True)
    figures, rows = write_report(bs, out_dir, values)
    print(to_markdown(rows, f'Run summary: {args.bag}'))
    print(f'{len(figures)} figures and summary.md/.csv/.json in {out_dir}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
