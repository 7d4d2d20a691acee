"""The fleet's plot: every vehicle's path seen from above, and the closest pairs' distance against time."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gcs.fleet.planner import FleetPlan
from gcs.fleet.separation import squared_distance_pieces
from gcs.planning.analysis import dense_times

MAX_PAIRS_DRAWN = 10  # the closest pairs; a fleet of 100 has 4950
SAMPLES_PER_PIECE = 32  # for drawing only: the reported minima are exact (gcs.fleet.separation)


def plot_fleet(fp: FleetPlan) -> Figure:
    """Top view (x-y, shared frame) of every flight, one colour per vehicle, start ○ and end ■; and the
    distance of the closest pairs against fleet time with the fleet's ``separation_m`` and each minimum."""
    fig = Figure(figsize=(14, 6.5), layout="constrained")
    top, dist = fig.subplots(1, 2, width_ratios=[1, 1.2])
    colours = [f"C{i % 10}" for i in range(len(fp.vehicles))]
    for vp, colour in zip(fp.vehicles, colours, strict=True):
        p = vp.flight.position(dense_times(vp.flight, SAMPLES_PER_PIECE))
        top.plot(p[:, 0], p[:, 1], color=colour, lw=1.6, label=f"{vp.vehicle.id} (start {vp.start_s:.2f} s)")
        top.plot(p[0, 0], p[0, 1], "o", color=colour, mfc="none")
        top.plot(p[-1, 0], p[-1, 1], "s", color=colour)
    frame = fp.fleet.frame.upper()
    top.set_xlabel(f"x [m] ({frame})")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    top.set_title(f"{fp.fleet.name}: paths from above (○ start, ■ end)")
    by_id = {vp.vehicle.id: vp for vp in fp.vehicles}
    pairs = sorted(fp.pairs, key=lambda r: r.separation.min_distance_m)[:MAX_PAIRS_DRAWN]
    for r in pairs:
        breaks, square = squared_distance_pieces(by_id[r.a].flight, by_id[r.b].flight)
        s = np.linspace(0.0, 1.0, SAMPLES_PER_PIECE)
        t = (breaks[:-1, None] + np.diff(breaks)[:, None] * s[None, :]).reshape(-1)
        d2 = np.stack([np.polyval(row[::-1], s) for row in square]).reshape(-1)
        (line,) = dist.plot(t, np.sqrt(np.maximum(d2, 0.0)), lw=1.3, label=f"{r.a} – {r.b}")
        dist.plot(r.separation.t_s, r.separation.min_distance_m, "v", color=line.get_color())
    dist.axhline(fp.fleet.separation_m, color="tab:red", ls="--", lw=1.0,
                 label=f"separation_m {fp.fleet.separation_m:g} m")  # fmt: skip
    dist.set_ylim(bottom=0.0)
    dist.set_xlabel("fleet time t [s]")
    dist.set_ylabel("distance [m]")
    dist.grid(alpha=0.3)
    more = f" (closest {len(pairs)} of {len(fp.pairs)})" if len(fp.pairs) > len(pairs) else ""
    dist.set_title(f"pairwise distance{more}; ▼ each pair's minimum")
    if pairs:
        dist.legend(loc="best", fontsize=8)
    return fig
