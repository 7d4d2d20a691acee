"""What the campaign asks of the worker processes of its own local cluster.

:class:`CampaignWorker` (a ``distributed`` worker plugin): the worker ignores SIGINT — a Ctrl-C in the
terminal reaches every process of the foreground group, and it is the campaign's to handle (stop starting
runs, let the flying ones finish) — and, when the worker closes, it stops the bundled vehicles it still
runs (a flight cancelled with its worker: SIGTERM, so each finishes its log; killed after ``stop_wait_s``).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any

from distributed import WorkerPlugin

STOP_WAIT_S = 15.0


class CampaignWorker(WorkerPlugin):
    name = "gcs-campaign-worker"

    def __init__(self, stop_wait_s: float = STOP_WAIT_S) -> None:
        self.stop_wait_s = stop_wait_s

    def setup(self, worker: Any) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        import psutil

        children = psutil.Process().children(recursive=True)
        for child in children:
            with contextlib.suppress(psutil.Error):
                child.terminate()
        _, alive = psutil.wait_procs(children, timeout=self.stop_wait_s)
        for child in alive:
            with contextlib.suppress(psutil.Error):
                child.kill()
