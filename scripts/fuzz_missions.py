"""Bad-missions fuzzer: generated and mutated mission files through ``gcs plan`` and ``gcs fly``.

The cases, the stubs and the checks are :mod:`rig.fuzz_missions` (its docstring says what each case must
give); this runs many and prints the table of outcomes by category.

Usage::

    python scripts/fuzz_missions.py --cases 10000 --seed 1
    python scripts/fuzz_missions.py --cases 500 --seed 7 --failures fuzz-failures/

A failing case is written to the failures folder with the reason, and the command that reproduces it.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the rigs (rig/) and this checkout's gcs

from rig.fuzz_missions import run_fuzz


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=10_000, help="how many cases (default 10000)")
    p.add_argument("--seed", type=int, default=1, help="seed of the generator (default 1)")
    p.add_argument("--failures", type=Path, default=Path("fuzz-failures"), help="where failing cases go")
    args = p.parse_args(argv)
    started = time.perf_counter()
    stats = run_fuzz(args.cases, args.seed, progress=sys.stderr)
    seconds = time.perf_counter() - started
    n = len(stats.results)
    print(stats.table())
    slowest = max(stats.results, key=lambda r: r.seconds)
    print(
        f"\n{n} cases in {seconds:.1f} s ({n / seconds:.1f} cases/s), seed {args.seed}; "
        f"slowest case {slowest.seconds:.2f} s ({slowest.case.category})"
    )
    failures = [r for r in stats.results if r.problems]
    if failures:
        args.failures.mkdir(parents=True, exist_ok=True)
        for i, r in enumerate(failures):
            stem = f"case-{i:04d}-{re.sub(r'[^a-z0-9]+', '-', r.case.category)}"
            path = args.failures / f"{stem}.yaml"
            path.write_bytes(r.case.data)
            path.with_suffix(".txt").write_text("\n".join(r.problems) + "\n", encoding="utf-8")
            if i < 20:
                print(
                    f"\nFAIL {r.case.category}: {r.problems[0][:600]}\n  reproduce: "
                    f"python -m gcs.cli.main plan {path}"
                )
        print(f"\n{len(failures)} failing cases written to {args.failures}/")
        return 1
    print("no failures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
