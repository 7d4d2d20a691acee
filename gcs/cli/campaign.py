"""``gcs campaign CAMPAIGN.yaml``: every mission × scenario × seed of a campaign file, each a lockstep flight
of the bundled vehicle at the machine's speed, on a Dask cluster; one row a run in a results table.
``gcs campaign-report RESULTS``: pass rates, error distributions and the worst runs (docs/campaigns.md).

Exit codes: 0 every run of the campaign completed; 1 some failed (their rows say why, their logs are kept);
2 a mistake in the campaign file or the options (nothing flown); 130 interrupted (the table keeps what
finished).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path
from typing import Any

from gcs.exitcode import ExitCode


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="fly many seeded lockstep flights (missions × scenarios × seeds) on "
                       "Dask", description=__doc__)  # fmt: skip
    p.add_argument("campaign", type=Path, help="campaign file (YAML, docs/campaigns.md)")
    p.add_argument("--out", type=Path,
                   help="results table, .parquet or .csv (default <name>.parquet); an existing one is "
                   "resumed: the runs already in it are not flown again")  # fmt: skip
    p.add_argument("--workers", type=int, help="worker processes of the local cluster (default: the cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="use this running Dask cluster (dask scheduler / dask worker) instead of a local "
                   "one")  # fmt: skip
    p.add_argument(
        "--logs", type=Path, help="flight logs of failed runs (default <out>-logs next to the table)"
    )
    p.add_argument(
        "--keep-logs", action="store_true", help="keep every run's flight logs, not only failed ones"
    )
    p.add_argument("--max-runs", type=int, default=None, metavar="N",
                   help="refuse a matrix of more runs than this (default 10000)")  # fmt: skip
    p.add_argument("--instance-base", type=int, default=None, metavar="I",
                   help="the bundled vehicles take the first free instances from I (default 200; at "
                   "most 254)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=run)

    r = sub.add_parser("campaign-report", help="pass rates, error distributions and worst runs of a "
                       "campaign's results", description=__doc__)  # fmt: skip
    r.add_argument("results", type=Path, help="results table of gcs campaign (.parquet or .csv)")
    r.add_argument("--worst", type=int, default=5, help="how many of the worst runs to list (default 5)")
    r.add_argument("--json", action="store_true", help="the report as one JSON object")
    r.set_defaults(run=run_report)


def run(args: argparse.Namespace) -> int:
    from gcs.campaign.errors import CampaignError
    from gcs.campaign.execute import execute
    from gcs.campaign.instances import DEFAULT_BASE
    from gcs.campaign.matrix import plan_runs, write_scenarios
    from gcs.campaign.model import DEFAULT_MAX_RUNS, load_campaign
    from gcs.campaign.table import ResultTable, table_format
    from gcs.cli.fly import Progress

    if args.workers is not None and args.workers < 1:
        raise CampaignError("--workers must be at least 1")
    if args.workers is not None and args.scheduler:
        raise CampaignError("--workers is for the local cluster: a --scheduler's cluster has its own")
    if args.max_runs is not None and args.max_runs < 1:
        raise CampaignError("--max-runs must be at least 1")
    campaign = load_campaign(args.campaign, max_runs=args.max_runs or DEFAULT_MAX_RUNS)
    out: Path = args.out or Path(f"{campaign.name}.parquet")
    table_format(out)
    table = ResultTable.open(out)
    logs = args.logs or out.with_name(f"{out.stem}-logs")
    files = write_scenarios(campaign, out.with_name(f"{out.stem}-scenarios"))
    base = DEFAULT_BASE if args.instance_base is None else args.instance_base
    runs = plan_runs(campaign, scenario_files=files, log_dir=logs, keep_logs=args.keep_logs,
                     instance_base=base)  # fmt: skip
    todo = sum(r.run_id not in table.ids for r in runs)
    say = _stderr
    say(f"gcs campaign: {campaign.name}: {len(runs)} runs ({len(campaign.missions)} missions × "
        f"{len(campaign.scenarios)} scenarios × {len(campaign.seeds)} seeds), {len(runs) - todo} in {out} "
        f"already, {todo} to fly")  # fmt: skip
    tally = None
    if todo:
        talk = Progress(sys.stderr, tty=sys.stderr.isatty(), quiet=args.quiet)
        with _Cluster(args) as client:

            def said(line: str) -> None:
                talk.clear()
                say(line)

            tally = execute(client, runs, table, status=talk.status, say=said)
        talk.clear()
        say(_done_line(tally, out, logs))
    ids = {r.run_id for r in runs}
    failed = sum(1 for row in table.rows if row["run_id"] in ids and row.get("exit_code") != 0)
    if tally is not None and tally.interrupted:
        return ExitCode.INTERRUPTED
    return ExitCode.FAILED if failed else ExitCode.OK


def _done_line(tally: Any, out: Path, logs: Path) -> str:
    kept = f"; failed runs' logs in {logs}" if tally.failed else ""
    stop = "interrupted: " if tally.interrupted else ""
    return f"gcs campaign: {stop}{tally.done} runs flown, {tally.failed} failed; results in {out}{kept}"


def _stderr(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


class _Cluster:
    """A Dask client: of the ``--scheduler``'s cluster, or of a local cluster of ``--workers`` processes
    of one thread each (one flight at a time each), closed with it."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        from distributed import Client, LocalCluster

        from gcs.campaign.errors import CampaignError

        if self.args.scheduler:
            try:
                self.client = Client(self.args.scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise CampaignError(f"--scheduler {self.args.scheduler}: cannot connect: {exc}") from None
            return self.client
        workers = self.args.workers or os.cpu_count() or 1
        self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                    dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
        self.client = Client(self.cluster)
        from gcs.campaign.workers import CampaignWorker

        self.client.register_plugin(CampaignWorker())
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def run_report(args: argparse.Namespace) -> int:
    from gcs.campaign.errors import CampaignError
    from gcs.campaign.report import build_report, render_text
    from gcs.campaign.table import read_rows

    if args.worst < 0:
        raise CampaignError("--worst must be 0 or more")
    report = build_report(read_rows(args.results), worst=args.worst)
    if args.json:
        sys.stdout.write(json.dumps(_json_safe(report)) + "\n")
    else:
        sys.stdout.write(render_text(report))
    return ExitCode.OK


def _json_safe(value: Any) -> Any:
    """NaN and infinities as null (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value
