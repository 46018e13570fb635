"""campaign: fly a campaign file's flights (in-process flights, on Dask) into one table.

Usage: ``campaign FILE [--out DIR] [--scheduler tcp://HOST:8786] [--workers N]
[--no-progress]``.  Named campaigns live in ``config/campaigns``.

Every flight is the scenario flown in one process (:mod:`pmeds_ros.flight`) with the file's
values, seed and faults; flights run on a Dask ``LocalCluster`` of this machine's cores (or
``--workers N``; ``--workers 0``: in this process, no Dask), or on the cluster of
``--scheduler``.  Output in ``--out`` (default ``runs/campaign_<name>``): ``results.csv``
(one row per flight: parameters, seed, every figure, pass/fail, written as each flight
finishes), ``distributions.png``, ``vs_<parameter>.png``, ``failing.md`` (each failing
flight with the command that flies it again through the graph and records a bag) and
``summary.md``.  Run again, it flies only what the table lacks: a killed campaign resumes.
Exit 0 when every flight passes, 1 when one fails, 2 on a bad file or bad use.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys


def _find(name: str) -> Path:
    """Return a campaign file: a path, or a name in config/campaigns."""
    path = Path(name)
    if path.is_file() or path.suffix:
        return path
    from pmeds_ros.tools.graph import config_dir
    for folder in (config_dir() / 'campaigns',
                   Path(__file__).resolve().parents[2] / 'config' / 'campaigns'):
        if (folder / f'{name}.yaml').is_file():
            return folder / f'{name}.yaml'
    return path


class _Bar:
    """A tqdm progress bar fed (done, total)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled, self.bar = enabled, None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=done, unit='flight', file=sys.stderr,
                            dynamic_ncols=True)
        else:
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def main(argv: list[str] | None = None) -> int:
    """Run a campaign; see the module docstring."""
    p = argparse.ArgumentParser(prog='campaign', description=__doc__.split('\n')[0])
    p.add_argument('file', help='campaign YAML file (or a name in config/campaigns)')
    p.add_argument('--out', default=None, help='output folder (default runs/campaign_<name>)')
    p.add_argument('--scheduler', default=None,
                   help='Dask scheduler address, e.g. tcp://HOST:8786 (default: a LocalCluster)')
    p.add_argument('--workers', type=int, default=None,
                   help='LocalCluster worker processes (default: cores; 0: no Dask)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = p.parse_args(argv)
    from pmeds_ros.campaign.spec import CampaignError, load_campaign
    if args.workers is not None and args.workers < 0:
        print('campaign: --workers must be >= 0', file=sys.stderr)
        return 2
    try:
        campaign = load_campaign(_find(args.file))
    except CampaignError as err:
        print(f'campaign: {err}', file=sys.stderr)
        return 2
    from pmeds_ros.campaign.figures import draw, write_failing, write_summary
    from pmeds_ros.campaign.run import run_campaign, TABLE
    out_dir = Path(args.out) if args.out else Path('runs') / f'campaign_{campaign.name}'
    total = len(campaign.cases())
    where = args.scheduler or ('this process' if args.workers == 0 else 'a LocalCluster')
    print(f'campaign {campaign.name}: {total} flights of {Path(campaign.scenario_ref).name} '
          f'on {where}; table {out_dir / TABLE}', file=sys.stderr)
    bar = _Bar(not args.no_progress)
    try:
        result = run_campaign(campaign, out_dir, args.scheduler, args.workers, bar)
    except ValueError as err:
        print(f'campaign: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('campaign: interrupted; the flights finished so far are in the table, run '
              'again to go on', file=sys.stderr)
        return 130
    finally:
        bar.close()
    rows = result['rows']
    figures = draw(campaign, rows, out_dir)
    failing = write_failing(campaign, rows, out_dir)
    write_summary(campaign, rows, out_dir, figures, failing)
    print(f'{result["flown"]} flown, {result["skipped"]} already in the table; '
          f'{len(rows) - len(failing)} of {len(rows)} pass')
    for row, command in failing[:5]:
        print(f'  fails: flight {row["index"]} ({row["failed_criteria"] or row["failure"]})\n'
              f'    {command}')
    if len(failing) > 5:
        print(f'  ... {len(failing) - 5} more in {out_dir / "failing.md"}')
    print(f'table, figures, failing.md, summary.md in {out_dir}')
    return 1 if failing else 0


if __name__ == '__main__':
    raise SystemExit(main())
