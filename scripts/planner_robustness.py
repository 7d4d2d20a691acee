"""Planner robustness: seeded random missions through the planner, every result checked independently.

The generator, the path through the planner and the independent checks are :mod:`rig.planner_robustness`
(its docstring says what is checked); this runs many cases and prints the summary.

Usage::

    python scripts/planner_robustness.py --cases 10000 --seed 1
    python scripts/planner_robustness.py --only 1234 --show      # reproduce one case, print its mission
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the rigs (rig/) and this checkout's gcs

from rig.planner_robustness import HANG_S, generate_case, run_case, summarise


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=1000, help="number of cases (default 1000)")
    parser.add_argument("--seed", type=int, default=1, help="first case seed; case i has seed SEED + i")
    parser.add_argument("--only", type=int, help="run the one case with this seed")
    parser.add_argument("--show", action="store_true", help="print each case's mission YAML")
    parser.add_argument("--hang", type=float, default=HANG_S, help="seconds after which a case is a hang")
    parser.add_argument("--progress", type=int, default=0, help="print a line every N cases")
    args = parser.parse_args(argv)
    seeds = [args.only] if args.only is not None else range(args.seed, args.seed + args.cases)
    results = []
    started = time.perf_counter()
    for n, seed in enumerate(seeds, 1):
        case = generate_case(seed)
        if args.show:
            print(f"# seed {seed}, mode {case.mode}, tags {' '.join(case.tags)}\n{case.yaml}")
        res = run_case(case, hang_s=args.hang)
        results.append(res)
        if args.show or (args.progress and n % args.progress == 0):
            print(f"[{n}] seed {seed}: {res.outcome} {res.detail} ({res.seconds:.3f} s)", flush=True)
    print(summarise(results, time.perf_counter() - started))
    return 1 if any(r.failed for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
