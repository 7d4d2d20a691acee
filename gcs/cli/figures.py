"""``gcs figures``: render the paper's figures to PNG files, from the figure missions shipped with gcs
(``missions/paper/`` in the repository) or ``--missions FOLDER``.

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
    p.add_argument("--missions", type=Path, help="a folder of figN_*.yaml figure missions (default: the ones "
                   "shipped with gcs, the repository's missions/paper/)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("figures"), help="output folder (created)")
    p.add_argument("--only", nargs="*", metavar="FIG", help="render only these (fig2 ... fig10; fig9 and "
                   "fig10 fly the bundled vehicle, once for both)")  # fmt: skip
    p.set_defaults(run=run)


def shipped_missions() -> Path:
    """The figure missions installed with gcs (gcs/data/paper; the repository's missions/paper links
    there)."""
    from importlib import resources

    return Path(str(resources.files("gcs") / "data" / "paper"))


def run(args: argparse.Namespace) -> int:
    from gcs.figures import find_missions, render  # matplotlib and the planner: 1.7 s, only here
    from gcs.plotting import save_figure

    folder = args.missions if args.missions is not None else shipped_missions()
    if not folder.is_dir():
        raise OutputError(f"{folder}: no such folder of figure missions")
    found = find_missions(folder)
    if args.only:
        found = {k: v for k, v in found.items() if k in args.only}
    if not found:
        raise OutputError(f"{folder}: no figN_*.yaml missions found")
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
