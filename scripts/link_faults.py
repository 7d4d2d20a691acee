"""Fly the example missions through the fault relay under every link condition, in both setpoint modes, and
print a markdown table: outcome and exit code, tracking RMS / max, achieved setpoint rate, what the relay
lost, duplicated, corrupted and reordered (gcs → vehicle / vehicle → gcs).

    python scripts/link_faults.py                              # the full matrix (24 flights, ~17 min)
    python scripts/link_faults.py --missions square --modes attitude --conditions "loss 20%" --repeat 3
    python scripts/link_faults.py --out table.md --json flights.json

One flight at a time, the vehicle in real time (see rig/flights.py for why): run it on an otherwise
idle machine. Exit status 0 when every flight completed within its bound or aborted safely with the code its
reason says, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the rigs (rig/) and this checkout's gcs, run from anywhere

from rig.flights import CONDITIONS, MATRIX, LossyFlight, fly_through_relay, markdown_table  # noqa: E402
from rig.ports import free_instance  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--missions", nargs="+", default=["square", "warehouse"], help="names in missions/")
    p.add_argument("--modes", nargs="+", default=["attitude", "position"], choices=("attitude", "position"))
    p.add_argument("--conditions", nargs="+", default=list(MATRIX), choices=list(CONDITIONS))
    p.add_argument("--seed", type=int, default=1, help="relay seed of the first repeat (then +1 each)")
    p.add_argument("--repeat", type=int, default=1, help="flights per cell")
    p.add_argument("--instance", type=int, default=100, help="first vehicle instance to try")
    p.add_argument("--max-error", type=float, help="pass --max-error M to gcs fly (default: its own)")
    p.add_argument("--logs", type=Path, help="keep the flight logs in this folder (default: a temporary one)")
    p.add_argument("--out", type=Path, help="also write the table here")
    p.add_argument("--json", type=Path, help="write every flight's row here")
    args = p.parse_args(argv)
    flights: list[LossyFlight] = []
    extra = () if args.max_error is None else ("--max-error", str(args.max_error))
    with tempfile.TemporaryDirectory(prefix="link-faults-") as tmp:
        log_dir = args.logs or Path(tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        for name in args.conditions:
            for mission in args.missions:
                for mode in args.modes:
                    for k in range(args.repeat):
                        instance = free_instance(args.instance, span=60, relay=True)
                        f = fly_through_relay(REPO / "missions" / f"{mission}.yaml", mode, CONDITIONS[name],
                                              instance=instance, log_dir=log_dir, seed=args.seed + k,
                                              cwd=REPO, extra_fly_args=extra)  # fmt: skip
                        flights.append(f)
                        r = f.row()
                        sys.stderr.write(f"{name:>20} {mission:>9} {mode:>8} seed {args.seed + k}: "
                                         f"{r['outcome']} (exit {r['exit']}) in {f.wall_s:.0f} s  "
                                         f"{r['result']}\n")  # fmt: skip
    table = markdown_table(flights)
    sys.stdout.write(table)
    if args.out is not None:
        args.out.write_text(table, encoding="utf-8")
    if args.json is not None:
        args.json.write_text(json.dumps([f.row() for f in flights], indent=1) + "\n", encoding="utf-8")
    return 0 if all(f.verdict[0] for f in flights) else 1


if __name__ == "__main__":
    sys.exit(main())
