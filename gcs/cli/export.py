"""``gcs export MISSION --to plan|waypoints|kml|geojson``: the planned trajectory for QGC and maps.

The mission is planned as ``gcs plan`` plans it; the trajectory is written as a polyline within
``--tolerance`` metres of it, geodetic through the mission's home (which it needs), altitudes AMSL.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.exitcode import ExitCode

FORMATS = ("plan", "waypoints", "kml", "geojson")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write the planned trajectory as a QGC plan, WPL, KML or GeoJSON",
                       description=__doc__)  # fmt: skip
    p.add_argument("mission", type=Path, help="mission file: YAML, QGroundControl .plan or .waypoints")
    p.add_argument("--to", required=True, choices=FORMATS, help="the output format")
    p.add_argument(
        "-o", "--out", type=Path, metavar="OUT",
        help="output file (default: <mission name>-trajectory.<format> in this folder)",
    )  # fmt: skip
    p.add_argument(
        "--tolerance", type=float, default=0.1, metavar="M",
        help="largest distance of the trajectory from the written polyline, m (default 0.1)",
    )  # fmt: skip
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from gcs.cli.output import write_text_atomic
    from gcs.export import MIN_TOLERANCE_M, SUFFIX, export

    if not MIN_TOLERANCE_M <= args.tolerance <= 1000.0:
        sys.stderr.write(
            f"gcs export: --tolerance must be in [{MIN_TOLERANCE_M:g}, 1000] m, got {args.tolerance}\n"
        )
        return ExitCode.USAGE
    text, line, mission = export(args.mission, args.to, tolerance_m=args.tolerance)
    out = args.out if args.out is not None else Path(f"{mission.name}-trajectory{SUFFIX[args.to]}")
    if out.resolve() == args.mission.resolve():
        sys.stderr.write(f"gcs export: {out} is the mission itself; give another --out\n")
        return ExitCode.USAGE
    write_text_atomic(out, text)
    sys.stdout.write(f"wrote {out}: {len(line.t_s)} points over {line.t_s[-1] - line.t_s[0]:.2f} s, within "
                     f"{line.max_error_m * 1e3:.1f} mm of the planned trajectory (tolerance "
                     f"{line.tolerance_m:g} m)\n")  # fmt: skip
    return ExitCode.OK
