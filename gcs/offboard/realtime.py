"""Real-time scheduling for the setpoint loop (Linux SCHED_FIFO), asked for and never required.

A 250 Hz loop in Python sleeps ~3.7 ms of every 4; the period error comes from when it wakes: preempted by
any other process on a busy machine, its p99 period error was 4.4 ms, and with SCHED_FIFO (priority 10,
the calling thread only — the recorder's thread stays a normal one) 1.1 ms under the same load (measured
on the 2-core machine of docs/performance.md with a load average of 5). The loop sleeps every tick, so it
cannot starve the machine; the kernel's RT throttling (95 % by default) bounds it anyway. Without the
privilege (CAP_SYS_NICE or an rtprio limit) the flight goes on at normal priority and says so.
"""

from __future__ import annotations

import os
import sys

SWITCH_INTERVAL_S = 0.0005
DEFAULT_PRIORITY = 10  # low among RT priorities: above every normal process, below the kernel's own threads


def request_realtime(priority: int = DEFAULT_PRIORITY, switch_interval_s: float = SWITCH_INTERVAL_S) -> str:
    """Try SCHED_FIFO for the calling thread; returns what happened, for the log.

    Also shortens the interpreter's GIL switch interval (5 ms by default): a woken setpoint thread waits at
    most that long for the GIL held by a busy thread (the recorder's), which is a period error by itself.
    """
    sys.setswitchinterval(switch_interval_s)
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return "real-time scheduling: not available on this system"
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"real-time scheduling: refused ({exc.strerror or exc}); normal priority"
    return f"real-time scheduling: SCHED_FIFO priority {priority}"
