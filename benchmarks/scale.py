"""Planning at scale: ``gcs plan`` of N-waypoint missions end to end, wall time and peak RSS.

Each mission is a seeded lawn-mower over a field (rows of 30 m, 3 m apart, altitude between 2 and 8 m),
a waypoint every 3 m and every 3.25 s (timed, so 20,000 waypoints last 18 h), with moderate limits: it
is feasible as written. Wall time depends on what else the machine runs; CPU time (user + system) much
less. ``gcs plan`` runs as a subprocess; its peak resident set comes from
``resource.getrusage(RUSAGE_CHILDREN)`` of a fresh helper process per run (ru_maxrss is the largest child
ever waited for, so each run gets its own parent).

    python benchmarks/scale.py                       # N = 200, 2000, 20000; every variant; markdown table
    python benchmarks/scale.py --sizes 200 2000      # fewer sizes
    python benchmarks/scale.py --variants feasibility "no feasibility"   # no CSV (the slow part)
    python benchmarks/scale.py --write M.yaml --n 20000   # only write a mission
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROW_M = 30.0
STEP_M = 3.0
SEGMENT_S = 3.25
SIZES = (200, 2000, 20000)
VARIANTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("feasibility", ()),
    ("feasibility + csv", ("--csv", "{csv}")),
    ("no feasibility", ("--no-feasibility",)),
    ("no feasibility + csv", ("--no-feasibility", "--csv", "{csv}")),
)


def lawn_mower_xyz_m(n: int, seed: int = 20261218) -> np.ndarray:
    """(n, 3) waypoints 3 m apart along rows of 30 m, boustrophedon, altitude a bounded random walk."""
    per_row = int(ROW_M / STEP_M)
    i = np.arange(n)
    row, k = i // per_row, i % per_row
    along = np.where(row % 2 == 0, k, per_row - 1 - k) * STEP_M
    rng = np.random.default_rng(seed)
    z = np.clip(5.0 + np.cumsum(rng.uniform(-0.3, 0.3, n)), 2.0, 8.0)
    return np.stack([along, row * STEP_M, z], axis=1)


def mission_yaml(n: int) -> str:
    """A timed min-snap mission of ``n`` waypoints (a row turn is a 3 m sideways step)."""
    xyz = lawn_mower_xyz_m(n)
    lines = [
        f"name: scale_{n}",
        "frame: enu",
        "home: {lat: 47.3977, lon: 8.5456, alt: 488.0}",
        "planner:",
        "  method: min_snap",
        "  yaw_method: min_accel",
        "  limits: {velocity: 5.0, acceleration: 4.0}",
        "waypoints:",
    ]
    for j, (x, y, z) in enumerate(xyz):
        lines.append(f"  - {{x: {x:.3f}, y: {y:.3f}, z: {z:.3f}, t: {j * SEGMENT_S:.2f}}}")
    return "\n".join(lines) + "\n"


def write_mission(path: Path, n: int) -> None:
    path.write_text(mission_yaml(n), encoding="utf-8")


_MEASURE = """
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": rc.returncode, "wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime,
                  "rss_mb": ru.ru_maxrss / 1024, "err": rc.stderr[-300:]}))
"""


def measure(cmd: list[str]) -> dict[str, object]:
    """Run ``cmd`` under a fresh parent: exit status, wall and CPU (user + system) seconds, peak RSS (MB),
    stderr's tail."""
    out = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], capture_output=True, text=True, check=True)
    result: dict[str, object] = json.loads(out.stdout)
    return result


def plan_command(mission: Path, extra: tuple[str, ...], csv: Path) -> list[str]:
    args = [a.format(csv=csv) for a in extra]
    return [sys.executable, "-m", "gcs.cli.main", "plan", str(mission), *args]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--write", type=Path, help="only write the mission of --n waypoints here")
    ap.add_argument("--n", type=int, default=20000)
    names = [name for name, _ in VARIANTS]
    ap.add_argument("--variants", nargs="+", choices=names, default=names, metavar="V", help=f"of {names}")
    args = ap.parse_args()
    if args.write:
        write_mission(args.write, args.n)
        return 0
    print("| N | variant | exit | wall s | CPU s | peak MB |")
    print("| ---: | --- | ---: | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            mission = Path(tmp) / f"scale_{n}.yaml"
            write_mission(mission, n)
            for name, extra in VARIANTS:
                if name not in args.variants:
                    continue
                csv = Path(tmp) / "s.csv"
                r = measure(plan_command(mission, extra, csv))
                cells = f"{r['rc']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['rss_mb']:.0f}"
                print(f"| {n} | {name} | {cells} |", flush=True)
                if r["rc"] != 0:
                    sys.stderr.write(f"N={n} {name}: {r['err']}\n")
                if csv.exists():
                    os.unlink(csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
