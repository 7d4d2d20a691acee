"""Bundled-vehicle speed: physics steps per second and real-time factor at 1 kHz, beside rotorpy.

One vehicle, fixed-step 1 kHz physics, controller and Kalman filter prediction at 500 Hz (the default
``control_decimation=2``; also at 1 kHz), 50 Hz position fixes, flying on the estimate — the way
``sim.runner`` drives it:

- ``dynamics only``: ``sim.dynamics.Dynamics`` RK4 with constant rotor speeds;
- ``hover``: ``SimVehicle`` holding a position target;
- ``tracking``: ``SimVehicle`` following the 10 s figure-9-like minimum-snap trajectory
  (``gcs.planning``), a new ``PositionTarget`` with velocity/acceleration feed-forward every step;
- rotorpy 3.0.0 ``simulate`` (``Multirotor`` with its default RK45 ``solve_ivp`` per step,
  ``SE3Control``, its IMU and motion-capture models, no estimator) at the same 1 kHz step, hovering
  (``HoverTraj``) and on the same trajectory (planned in ENU with the same planner, fed to rotorpy through
  its trajectory interface), and with rotorpy's own ``MinSnap`` planner through the same waypoints.

Each case runs ``--repeat`` times; the best is reported. Prints a markdown table.

    python benchmarks/sim.py [--quick] [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

# Run as a script, this file's folder comes first on sys.path and "sim" would be this file, not the
# package: put the repository root there instead.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import numpy as np  # noqa: E402

from gcs.planning import Trajectory, Waypoints, plan_waypoints  # noqa: E402
from sim.dynamics import Dynamics  # noqa: E402
from sim.interfaces import PositionTarget  # noqa: E402
from sim.params import default_params  # noqa: E402
from sim.vehicle import SimVehicle  # noqa: E402

DT = 0.001
WAYPOINTS_NED = np.array([[0, 0, -1], [2, 1, -2], [4, -1, -1.5], [2, -3, -2.5], [0, 0, -1.0]], dtype=float)
TIMES = np.array([0.0, 2.5, 5.0, 7.5, 10.0])
YAWS = np.array([0.0, 0.5, 1.0, 0.5, 0.0])
STOPS = np.array([True, False, False, False, True])


def trajectory(frame: str) -> Trajectory:
    pos = WAYPOINTS_NED if frame == "ned" else WAYPOINTS_NED[:, [1, 0, 2]] * [1, 1, -1]
    yaw = YAWS if frame == "ned" else np.pi / 2 - YAWS
    wp = Waypoints(times=TIMES, pos=pos, yaw=yaw, stops=STOPS)
    return plan_waypoints(wp, method="min_snap", yaw_method="min_snap", frame=frame)


def best_of(repeat: int, fn: Callable[[], float]) -> float:
    return min(fn() for _ in range(repeat))


# -- ours -----------------------------------------------------------------------------------------
def ours_dynamics(duration: float) -> float:
    p = default_params()
    dyn = Dynamics(p, dt=DT)
    h = p.hover_rotor_speed_radps
    cmd = (h, h * 1.001, h, h * 0.999)
    dyn.reset(pos_ned_m=(0, 0, -100.0), rotor_speed_radps=(h,) * 4)
    n = round(duration / DT)
    t0 = time.perf_counter()
    for _ in range(n):
        dyn.step(cmd)
    return time.perf_counter() - t0


def ours_hover(duration: float, decimation: int = 2) -> float:
    v = SimVehicle(default_params(), None, np.random.default_rng(1), dt=DT, control_decimation=decimation)
    v.reset((0.0, 0.0, -1.0), 0.0, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -1.0]), yaw_rad=0.0)
    n = round(duration / DT)
    t0 = time.perf_counter()
    for _ in range(n):
        v.step(target)
    return time.perf_counter() - t0


def ours_tracking(duration: float, errors: list[float] | None = None, decimation: int = 2) -> float:
    traj = trajectory("ned")
    v = SimVehicle(default_params(), None, np.random.default_rng(1), dt=DT, control_decimation=decimation)
    n = round(duration / DT)
    t = np.minimum(np.arange(n + 1) * DT, traj.end_time)
    P, V, A = traj.position(t, 0), traj.position(t, 1), traj.position(t, 2)
    Y, YR = traj.yaw(t, 0), traj.yaw(t, 1)
    v.reset(P[0], float(Y[0]), hovering=True)
    err = 0.0
    t0 = time.perf_counter()
    for i in range(n):
        v.step(PositionTarget(P[i], V[i], A[i], float(Y[i]), float(YR[i])))
        if errors is not None:
            d = v.dynamics.s
            e = (d[0] - P[i + 1, 0]) ** 2 + (d[1] - P[i + 1, 1]) ** 2 + (d[2] - P[i + 1, 2]) ** 2
            err = max(err, e)
            errors.append(e)
    return time.perf_counter() - t0


# -- rotorpy --------------------------------------------------------------------------------------
class _GcsTrajectory:
    """Our planned (ENU) trajectory behind rotorpy's trajectory interface."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj = traj

    def update(self, t: float) -> dict[str, Any]:
        tt = [min(t, self.traj.end_time)]
        tr = self.traj
        return {
            "x": tr.position(tt, 0)[0],
            "x_dot": tr.position(tt, 1)[0],
            "x_ddot": tr.position(tt, 2)[0],
            "x_dddot": tr.position(tt, 3)[0],
            "x_ddddot": tr.position(tt, 4)[0],
            "yaw": float(tr.yaw(tt, 0)[0]),
            "yaw_dot": float(tr.yaw(tt, 1)[0]),
            "yaw_ddot": float(tr.yaw(tt, 2)[0]),
        }


def rotorpy_run(duration: float, which: str) -> float:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.estimators.nullestimator import NullEstimator
    from rotorpy.sensors.external_mocap import MotionCapture
    from rotorpy.sensors.imu import Imu
    from rotorpy.simulate import simulate
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.trajectories.minsnap import MinSnap
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import NoWind
    from rotorpy.world import World

    enu = trajectory("enu")
    if which == "hover":
        traj: Any = HoverTraj(x0=np.array([0.0, 0.0, 1.0]))
        x0 = np.array([0.0, 0.0, 1.0])
    elif which == "gcs":
        traj = _GcsTrajectory(enu)
        x0 = enu.position([0.0], 0)[0]
    else:
        pts = WAYPOINTS_NED[:, [1, 0, 2]] * [1, 1, -1]
        traj = MinSnap(points=pts, yaw_angles=np.pi / 2 - YAWS, v_avg=1.2, verbose=False)
        x0 = pts[0]
    hover_speed = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    state = {
        "x": x0,
        "v": np.zeros(3),
        "q": np.array([0, 0, 0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, hover_speed),
    }
    vehicle = Multirotor(quad_params, initial_state=state)
    controller = SE3Control(quad_params)
    world = World.empty((-10, 10, -10, 10, -10, 10))
    mocap_params = {
        "pos_noise_density": 0.0005 * np.ones(3),
        "vel_noise_density": 0.0010 * np.ones(3),
        "att_noise_density": 0.0005 * np.ones(3),
        "rate_noise_density": 0.0005 * np.ones(3),
        "vel_artifact_max": 5,
        "vel_artifact_prob": 0.001,
        "rate_artifact_max": 1,
        "rate_artifact_prob": 0.0002,
    }
    mocap = MotionCapture(sampling_rate=1 / DT, mocap_params=mocap_params, with_artifacts=False)
    imu = Imu(p_BS=np.zeros(3), R_BS=np.eye(3), sampling_rate=1 / DT)
    t0 = time.perf_counter()
    simulate(
        world, state, vehicle, controller, traj, NoWind(), imu, mocap, NullEstimator(),
        duration, DT, 0.25, use_mocap=False, terminate=False,
    )  # fmt: skip
    return time.perf_counter() - t0


# -- report ---------------------------------------------------------------------------------------
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s per case, one repeat")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per case")
    args = ap.parse_args()
    duration = 2.0 if args.quick else args.duration
    repeat = 1 if args.quick else args.repeat
    rp_duration = min(duration, 2.0 if args.quick else 5.0)  # rotorpy is slow: fewer seconds, same rate

    rows: list[tuple[str, float, float]] = []  # name, simulated s, wall s

    def add(name: str, sim_s: float, fn: Callable[[], float]) -> None:
        rows.append((name, sim_s, best_of(repeat, fn)))

    add("ours: dynamics only (RK4, 1 kHz)", duration, lambda: ours_dynamics(duration))
    add("ours: SimVehicle hover (ctrl + KF at 500 Hz)", duration, lambda: ours_hover(duration))
    add("ours: SimVehicle tracking (ctrl + KF at 500 Hz)", duration, lambda: ours_tracking(duration))
    add("ours: SimVehicle hover (ctrl + KF at 1 kHz)", duration, lambda: ours_hover(duration, 1))
    add("ours: SimVehicle tracking (ctrl + KF at 1 kHz)", duration, lambda: ours_tracking(duration, None, 1))
    add("rotorpy simulate: hover", rp_duration, lambda: rotorpy_run(rp_duration, "hover"))
    add("rotorpy simulate: same trajectory", rp_duration, lambda: rotorpy_run(rp_duration, "gcs"))
    add("rotorpy simulate: its MinSnap", rp_duration, lambda: rotorpy_run(rp_duration, "minsnap"))

    errs: list[float] = []
    ours_tracking(min(duration, 11.0), errs)
    e = np.sqrt(np.array(errs))

    rate = {name: sim_s / DT / wall for name, sim_s, wall in rows}
    ref = {"hover": rate["rotorpy simulate: hover"], "tracking": rate["rotorpy simulate: same trajectory"]}
    print(f"1 kHz fixed step (dt = {DT * 1e3:g} ms); best of {repeat}; simulated {duration:g} s "
          f"(rotorpy {rp_duration:g} s)\n")  # fmt: skip
    print("| case | steps/s | µs/step | real-time factor | vs rotorpy (same case) |")
    print("|---|---:|---:|---:|---:|")
    for name, _, _ in rows:
        r = rate[name]
        key = "hover" if "hover" in name else "tracking"
        vs = f"{r / ref[key]:.1f}×" if name.startswith("ours: SimVehicle") else ""
        print(f"| {name} | {r:,.0f} | {1e6 / r:.1f} | {r * DT:.1f}× | {vs} |")
    print(f"\ntracking error of ours on that run: RMS {np.sqrt(np.mean(e**2)) * 100:.1f} cm, "
          f"max {e.max() * 100:.1f} cm")  # fmt: skip


if __name__ == "__main__":
    main()
