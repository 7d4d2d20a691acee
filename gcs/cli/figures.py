"""``gcs figures``: render the paper's figures from ``missions/paper/`` to PNG files.

Figures 9 and 10 are a flight of the bundled vehicle (lockstep, as fast as the machine goes, a fixed seed:
about 20 s), flown once for both; ``--only`` without them flies nothing."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.cli.output import OutputError, write_atomic
from gcs.exitcode import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="render the paper's figures to PNG", description=__doc__)
    p.add_argument("--missions", type=Path, default=Path("missions/paper"), help="figure missions folder")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output folder (created)")
    p.add_argument("--only", nargs="*", metavar="FIG", help="render only these (fig2 ... fig10; fig9 and "
                   "fig10 fly the bundled vehicle, once for both)")  # fmt: skip
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from gcs.figures import find_missions, render  # matplotlib and the planner: 1.7 s, only here
    from gcs.plotting import save_figure

    if not args.missions.is_dir():
        raise OutputError(f"{args.missions}: no such folder of figure missions")
    found = find_missions(args.missions)
    if args.only:
        found = {k: v for k, v in found.items() if k in args.only}
    if not found:
        raise OutputError(f"{args.missions}: no figN_*.yaml missions found")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{args.out}: cannot create: {exc.strerror or exc}") from None

    def status(text: str) -> None:
        sys.stderr.write(f"gcs figures: {text}\n")
        sys.stderr.flush()

    for key, path in found.items():
        fig = render(key, path, status=status)
        target = args.out / f"{key}.png"
        write_atomic(target, lambda tmp, f=fig: save_figure(f, tmp, fmt="png"))  # type: ignore[misc]
        sys.stdout.write(f"{key}: {path} -> {target}\n")
    return ExitCode.OK
