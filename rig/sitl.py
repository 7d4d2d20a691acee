"""Test rig for the real autopilots: ArduCopter SITL and PX4 SITL with SIH, from ``../shared/sitl``.

Each rig runs its binary in a fresh temporary directory (removed on :meth:`Sitl.stop`), in a session and
process group of its own, with its console in ``sitl.log`` there (:meth:`Sitl.log_tail`). It takes an
instance number no other rig holds (an ``flock`` on ``/tmp/gcs-sitl-<arducopter|px4>-<N>.lock`` for the
rig's lifetime) and whose ports are all free (a bind test of each), from 30..89 — 0..29 are left to people
running SITLs by hand::

    with ArduCopterSitl(speedup=4) as sitl:
        sitl.wait_ready(60)
        subprocess.run(["gcs", "fly", mission, "--connect", sitl.connection], ...)

ArduCopter instance N (``-I N``): SERIAL0 on TCP 5760+10N is the flight link (:attr:`Sitl.connection`),
SERIAL1 on 5762+10N the observer's (:attr:`Sitl.observer_connection`), SERIAL2 on 5763+10N the rig's own
(readiness, :meth:`Sitl.read_params`): a SET_MESSAGE_INTERVAL holds for the channel across TCP reconnects,
so the rig never asks for streams where gcs or the observer will connect. Each TCP port serves one client
at a time; a second client's connect succeeds but it hears nothing until the first one leaves. The SITL
also binds UDP 5501+10N. It exits as soon as its parent process does (it polls ``getppid()``): the process
that started the rig must outlive it.

PX4 instance N (``-i N``, sysid 1+N): the stock ``px4-rc.mavlink`` sends the API/offboard link to UDP 14549
for every instance above 9 (not 14540+N) and the GCS link of every instance to 14550. The rig puts its own
``px4-rc.mavlink`` first on PATH (the startup script looks it up there) with per-instance ports only: GCS
link 18570+N → 18670+N (observer, ``udpin``), API/offboard link 14580+N → 14540+N (gcs, ``udpin``), and a
rig link 14280+N → 14030+N in custom mode without forwarding, which the rig answers from a port of its own
(:meth:`Sitl.read_params`). The stock camera, gimbal and SIH-display links are not started. Instances whose
14540+N would be another instance's 14580+M (N − M = 40) are never used: PX4 instances are 89..80, 59..50
and 39..30, tried in that order. ``px4`` also keeps ``/tmp/px4_lock-N`` and ``/tmp/px4-sock-N``; an
instance whose lock is held or whose socket answers is busy. The readiness check listens on 14540+N (bound
without SO_REUSEADDR, nothing sent) and closes it; PX4 goes on sending there, for gcs to bind.

Readiness (:meth:`Sitl.wait_ready`) comes from the vehicle's own messages, never a fixed sleep. Vehicle
time runs at ``speedup`` × wall time in both (``--speedup``; ``PX4_SIM_SPEED_FACTOR``, which SIH honours),
and so do their message rates: ArduCopter's 1 Hz HEARTBEAT comes 8 times a second at ``speedup=8``.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import select
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar, Self

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from rig.ports import port_free

SITL_DIR = Path(os.environ.get("GCS_SITL_DIR") or Path(__file__).resolve().parents[2] / "shared" / "sitl")

KINDS = ("arducopter", "px4", "px4_lownoise")
LOCK_DIR = Path("/tmp")  # not TMPDIR: every run on the machine must see the same locks (PX4's are here too)
RIG_SYSID, RIG_COMPID = 250, 190  # not 255: the rig must not look like the gcs under test
PREARM_BIT = mavlink2.MAV_SYS_STATUS_PREARM_CHECK  # 0x10000000

_STDOUT_TAIL_BYTES = 64 * 1024


class SitlError(RuntimeError):
    """A SITL could not be started, did not become ready, or did not answer."""


def sitl_binary(kind: str) -> Path:
    if kind == "arducopter":
        return SITL_DIR / "ardupilot" / "arducopter"
    if kind in ("px4", "px4_lownoise"):
        return SITL_DIR / "px4" / kind
    raise ValueError(f"unknown SITL kind {kind!r}: expected one of {', '.join(KINDS)}")


def sitl_missing_reason(kind: str) -> str | None:
    """Why SITL ``kind`` cannot run here (for ``pytest.skip``), or None when it can."""
    binary = sitl_binary(kind)
    if os.uname().sysname != "Linux" or os.uname().machine != "x86_64":
        return f"{kind} SITL: the prebuilt binaries are x86-64 Linux, this is {os.uname().machine}"
    needed = [binary]
    if kind == "arducopter":
        needed.append(SITL_DIR / "ardupilot" / "copter.parm")
    else:
        needed += [SITL_DIR / "px4" / f for f in ("etc/init.d-posix/rcS", "modules.txt", "px4-alias.sh")]
    for path in needed:
        if not path.is_file():
            return f"{kind} SITL: {path} not found (GCS_SITL_DIR: the directory with ardupilot/ and px4/)"
    if not os.access(binary, os.X_OK):
        return f"{kind} SITL: {binary} is not executable"
    return None


class _Lock:
    """An exclusive, non-blocking ``flock`` held until :meth:`release` (or the process's death)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd: int | None = None

    def acquire(self) -> bool:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError:
            return False  # e.g. another user's lock file: not ours to take
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        self.fd = fd
        return True

    def release(self) -> None:
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


class _Link:
    """A MAVLink endpoint on a plain socket, decoded by pymavlink's codec: no mavutil, which binds ``udpin``
    with SO_REUSEADDR (so a second binder would silently share the port) and prints and sleeps on TCP
    retries. The rig never sends HEARTBEATs."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int] | None = None) -> None:
        self.sock = sock
        self.peer = peer
        self.mav = mavlink2.MAVLink(None, srcSystem=RIG_SYSID, srcComponent=RIG_COMPID)
        self.mav.robust_parsing = True

    @classmethod
    def tcp(cls, port: int, timeout_s: float = 2.0) -> _Link:
        sock = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return cls(sock)

    @classmethod
    def udp_listen(cls, port: int) -> _Link:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            sock.close()
            raise
        return cls(sock)

    @classmethod
    def udp_to(cls, port: int) -> _Link:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        return cls(sock, ("127.0.0.1", port))

    def send(self, msg: Any) -> None:
        data = msg.pack(self.mav)
        if self.sock.type == socket.SOCK_STREAM:
            self.sock.sendall(data)
        elif self.peer is not None:
            self.sock.sendto(data, self.peer)

    def recv(self, timeout_s: float) -> list[Any]:
        ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        if not ready:
            return []
        try:
            data = self.sock.recv(65535)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            return []
        if not data and self.sock.type == socket.SOCK_STREAM:
            raise SitlError("the SITL closed the connection")
        msgs = self.mav.parse_buffer(data) or []
        return [m for m in msgs if m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN")]

    def close(self) -> None:
        self.sock.close()


@dataclass(frozen=True)
class Readiness:
    """What :meth:`Sitl.wait_ready` saw."""

    elapsed_s: float  # wall seconds from start() to ready
    autopilot: int  # HEARTBEAT.autopilot: 3 ArduPilot, 12 PX4
    vehicle_type: int  # HEARTBEAT.type
    sysid: int
    boot_s: float  # the vehicle's own clock (time_boot_ms) when it was ready
    sim_rate: float | None  # vehicle seconds per wall second while waiting (≈ the speed-up); None: too short
    statustexts: tuple[str, ...]  # STATUSTEXTs seen while waiting (ArduPilot's; PX4's onboard link has none)


class _ReadyState:
    """The readiness conditions, each with what was last seen, for the timeout message."""

    def __init__(self, names: dict[str, str]) -> None:
        self.descriptions = names
        self.met: dict[str, bool] = dict.fromkeys(names, False)
        self.seen: dict[str, str] = {}
        self.heartbeat: Any = None
        self.statustexts: list[str] = []
        self.first_boot: tuple[float, int] | None = None
        self.last_boot: tuple[float, int] | None = None

    def set(self, name: str, ok: bool, seen: str) -> None:
        self.met[name] = ok
        self.seen[name] = seen

    def missing(self) -> list[str]:
        missing = [k for k, ok in self.met.items() if not ok]
        return [f"{self.descriptions[k]} (last: {self.seen.get(k, 'nothing')})" for k in missing]

    def clock(self, msg: Any) -> None:
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is None:
            return
        now = time.monotonic()
        if self.first_boot is None:
            self.first_boot = (now, int(boot_ms))
        self.last_boot = (now, int(boot_ms))


_LIVE: dict[int, Sitl] = {}  # started and not stopped: atexit stops them (and removes their directories)


@atexit.register
def _stop_all() -> None:
    for sitl in list(_LIVE.values()):
        sitl.stop()


class Sitl:
    """One SITL process. Use as a context manager (``__enter__`` starts it, ``__exit__`` stops it), then
    :meth:`wait_ready`; :attr:`connection` is the flight link for gcs."""

    kind: str
    lock_kind: ClassVar[str]
    autopilot: ClassVar[int]
    INSTANCES: ClassVar[tuple[int, ...]]

    def __init__(
        self,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        instances: Iterable[int] | None = None,
    ) -> None:
        """``params``: set at boot over the defaults (ArduPilot: an extra ``--defaults`` file; PX4:
        ``param set`` in the instance's ``px4-rc.params``). ``instances``: the instance numbers to try."""
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = float(speedup)
        self.params = dict(params or {})
        self.instances = tuple(instances) if instances is not None else self.INSTANCES
        self.instance: int | None = None
        self.workdir: Path | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.returncode: int | None = None
        self.ready: Readiness | None = None
        self._lock: _Lock | None = None
        self._log_file: Any = None
        self._t_start = 0.0
        self._final_tail: list[str] = []
        self._kept_param_link: _Link | None = None

    # --- subclass hooks -------------------------------------------------------------------------------
    def ports(self, n: int) -> dict[str, tuple[int, int]]:
        """Every port instance ``n`` needs free: name → (port, SOCK_STREAM | SOCK_DGRAM)."""
        raise NotImplementedError

    def bound_ports(self, n: int) -> set[tuple[int, int]]:
        """The ports the SITL itself binds (checked once it is ready)."""
        raise NotImplementedError

    def _command(self, n: int, workdir: Path) -> tuple[list[str], dict[str, str], Path]:
        """(argv, environment, working directory) for instance ``n``, after preparing ``workdir``."""
        raise NotImplementedError

    def _instance_busy(self, n: int) -> str | None:
        return None

    def _cleanup_instance(self, n: int) -> None:
        return None

    def _ready_conditions(self) -> dict[str, str]:
        raise NotImplementedError

    def _ready_link(self) -> _Link:
        raise NotImplementedError

    def _ready_poll(self, link: _Link, state: _ReadyState, *, first: bool) -> None:
        """Called about once a second while waiting (ArduPilot: ask for the messages)."""
        return None

    def _ready_done(self, link: _Link) -> None:
        return None

    def _ready_update(self, msg: Any, state: _ReadyState) -> None:
        raise NotImplementedError

    def _param_link(self) -> _Link:
        raise NotImplementedError

    # --- addresses ------------------------------------------------------------------------------------
    def _n(self) -> int:
        if self.instance is None:
            raise SitlError(f"{self.kind} SITL not started")
        return self.instance

    @property
    def connection(self) -> str:
        """The gcs connection string of the flight link."""
        raise NotImplementedError

    @property
    def observer_connection(self) -> str:
        """A second link, for a test that watches what gcs does (pymavlink connection string)."""
        raise NotImplementedError

    @property
    def sysid(self) -> int:
        raise NotImplementedError

    @property
    def pid(self) -> int:
        if self.proc is None:
            raise SitlError(f"{self.kind} SITL not started")
        return self.proc.pid

    @property
    def log_path(self) -> Path | None:
        return self.workdir / "sitl.log" if self.workdir is not None else None

    # --- lifecycle ------------------------------------------------------------------------------------
    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def start(self) -> Self:
        """Start the SITL (not waiting for it: see :meth:`wait_ready`). With ``setpriv`` installed it gets
        SIGKILL when the thread that started it ends (PR_SET_PDEATHSIG), so a killed pytest leaves no SITL
        behind: start it from a thread that outlives it (the main thread)."""
        if self.proc is not None:
            raise SitlError(f"{self.kind} SITL already started")
        reason = sitl_missing_reason(self.kind)
        if reason is not None:
            raise SitlError(reason)
        self._take_instance()
        n = self._n()
        try:
            self._remove_stale_workdirs()
            self.workdir = Path(tempfile.mkdtemp(prefix=f"gcs-sitl-{self.lock_kind}-{n}-"))
            argv, env, cwd = self._command(n, self.workdir)
            setpriv = shutil.which("setpriv")
            if setpriv is not None:
                argv = [setpriv, "--pdeathsig", "KILL", "--", *argv]
            # closed in stop()
            self._log_file = open(self.workdir / "sitl.log", "wb")  # noqa: SIM115
            self._t_start = time.monotonic()
            self.proc = subprocess.Popen(
                argv,
                cwd=cwd,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=self._log_file,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                close_fds=True,
            )
        except BaseException:
            self.stop()
            raise
        _LIVE[id(self)] = self
        return self

    def _take_instance(self) -> None:
        skipped: list[str] = []
        for n in self.instances:
            lock = _Lock(LOCK_DIR / f"gcs-sitl-{self.lock_kind}-{n}.lock")
            if not lock.acquire():
                skipped.append(f"{n}: locked by another rig")
                continue
            ports = self.ports(n).items()
            taken = [f"{name} {port}" for name, (port, typ) in ports if not port_free(port, typ)]
            busy = ", ".join(taken) or self._instance_busy(n)
            if busy:
                lock.release()
                skipped.append(f"{n}: {busy} in use")
                continue
            self._lock, self.instance = lock, n
            return
        tried = list(self.instances)
        raise SitlError(f"{self.kind} SITL: no free instance among {tried}: {'; '.join(skipped)}")

    def _remove_stale_workdirs(self) -> None:
        """Directories left by rigs whose process died without stop() (their SITL died with them): one whose
        instance lock is free (or ours) belongs to nobody."""
        for path in Path(tempfile.gettempdir()).glob(f"gcs-sitl-{self.lock_kind}-*-*"):
            n = path.name.split("-")[3]
            if not n.isdigit():
                continue
            if int(n) == self.instance:
                shutil.rmtree(path, ignore_errors=True)
                continue
            lock = _Lock(LOCK_DIR / f"gcs-sitl-{self.lock_kind}-{n}.lock")
            if lock.acquire():
                shutil.rmtree(path, ignore_errors=True)
                if self._instance_busy(int(n)) is None:
                    self._cleanup_instance(int(n))
                lock.release()

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def process_group_alive(self) -> bool:
        """Any process (not a zombie) left in the SITL's process group."""
        return self.proc is not None and bool(_group_members(self.proc.pid))

    def stop(self) -> int | None:
        """SIGTERM to the process group, up to 5 s, then SIGKILL; then remove the directory and release the
        instance. Safe to call twice. Returns the exit status (negative: killed by that signal)."""
        if self._kept_param_link is not None:
            self._kept_param_link.close()
            self._kept_param_link = None
        proc = self.proc
        if proc is not None:
            pgid = proc.pid
            if proc.poll() is None or _group_members(pgid):
                _killpg(pgid, signal.SIGTERM)
                deadline = time.monotonic() + 5.0
                while time.monotonic() < deadline and (proc.poll() is None or _group_members(pgid)):
                    time.sleep(0.05)
                if proc.poll() is None or _group_members(pgid):
                    _killpg(pgid, signal.SIGKILL)
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(5.0)
                    deadline = time.monotonic() + 2.0
                    while time.monotonic() < deadline and _group_members(pgid):
                        time.sleep(0.05)
            self.returncode = proc.poll()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        if self.workdir is not None:
            self._final_tail = self._read_tail(200)
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.workdir = None
        if self.instance is not None and (proc is None or not _group_members(proc.pid)):
            self._cleanup_instance(self.instance)
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        _LIVE.pop(id(self), None)
        return self.returncode

    def log_tail(self, n: int = 40) -> str:
        """The last ``n`` lines of the SITL's console (kept after stop())."""
        lines = self._read_tail(n) if self.workdir is not None else self._final_tail
        return "\n".join(lines[-n:])

    def _read_tail(self, n: int) -> list[str]:
        path = self.log_path
        if path is None:
            return []
        try:
            with open(path, "rb") as f:
                f.seek(0, os.SEEK_END)
                size = f.tell()
                f.seek(max(0, size - _STDOUT_TAIL_BYTES))
                data = f.read()
        except OSError:
            return []
        return data.decode("utf-8", "replace").splitlines()[-n:]

    def cpu_seconds(self) -> float:
        """User + system CPU time the SITL process has used so far (all its threads)."""
        fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def _fail(self, what: str) -> SitlError:
        pid = self.proc.pid if self.proc else None
        state = "running" if self.alive() else f"exited with {self.proc.poll() if self.proc else None}"
        return SitlError(
            f"{self.kind} SITL (instance {self.instance}, pid {pid}, {state}): {what}\n"
            f"--- last lines of its console ---\n{self.log_tail(30)}"
        )

    # --- readiness ------------------------------------------------------------------------------------
    def default_ready_timeout(self) -> float:
        return 15.0 + 90.0 / self.speedup

    def wait_ready(self, timeout_s: float | None = None) -> Readiness:
        """Wait until the vehicle says it can arm: its HEARTBEAT, a 3D GPS fix, the EKF with an absolute
        position, LOCAL_POSITION_NED, and the pre-arm bit healthy in SYS_STATUS — from its own MAVLink
        messages on the rig's link, which is closed again before returning. Raises :class:`SitlError` with
        what was missing and the console's last lines on timeout or if the SITL exits."""
        if self.proc is None:
            raise SitlError(f"{self.kind} SITL not started")
        timeout = self.default_ready_timeout() if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout
        state = _ReadyState(self._ready_conditions())
        link = self._connect_ready_link(deadline)
        try:
            last_poll = 0.0
            while not all(state.met.values()):
                now = time.monotonic()
                if not self.alive():
                    raise self._fail(f"exited while waiting to be ready; still missing: {state.missing()}")
                if now > deadline:
                    raise self._fail(f"not ready within {timeout:.0f} s; still missing: {state.missing()}")
                if now - last_poll >= 1.0:
                    self._ready_poll(link, state, first=last_poll == 0.0)
                    last_poll = now
                try:
                    msgs = link.recv(min(0.2, max(0.0, deadline - now)))
                except (SitlError, OSError) as exc:
                    raise self._fail(f"{exc} while waiting; still missing: {state.missing()}") from None
                for msg in msgs:
                    if msg.get_srcSystem() != self.sysid:
                        continue
                    if msg.get_type() == "STATUSTEXT":
                        state.statustexts.append(str(msg.text))
                    state.clock(msg)
                    self._ready_update(msg, state)
            self._ready_done(link)
        finally:
            link.close()
        missing = sorted(self.bound_ports(self._n()) - _bound_ports(self.pid))
        if missing:
            raise self._fail(f"ready, but it has not bound {missing} (someone else took them?)")
        elapsed = time.monotonic() - self._t_start
        hb = state.heartbeat
        boot_s, rate = 0.0, None
        if state.first_boot is not None and state.last_boot is not None:
            boot_s = state.last_boot[1] / 1000.0
            wall = state.last_boot[0] - state.first_boot[0]
            if wall >= 1.0:
                rate = (state.last_boot[1] - state.first_boot[1]) / 1000.0 / wall
        self.ready = Readiness(
            elapsed_s=elapsed,
            autopilot=int(hb.autopilot),
            vehicle_type=int(hb.type),
            sysid=self.sysid,
            boot_s=boot_s,
            sim_rate=rate,
            statustexts=tuple(state.statustexts),
        )
        return self.ready

    def _connect_ready_link(self, deadline: float) -> _Link:
        while True:
            try:
                return self._ready_link()
            except OSError as exc:
                if not self.alive():
                    raise self._fail("exited before its MAVLink port opened") from None
                if time.monotonic() > deadline:
                    raise self._fail(f"its MAVLink port did not open: {exc}") from None
                time.sleep(0.1)

    def _heartbeat(self, msg: Any, state: _ReadyState) -> None:
        if msg.get_srcComponent() != 1:
            return
        ok = int(msg.autopilot) == self.autopilot
        state.set("heartbeat", ok, f"autopilot {msg.autopilot}, type {msg.type}, status {msg.system_status}")
        if ok:
            state.heartbeat = msg

    @staticmethod
    def _common_update(msg: Any, state: _ReadyState) -> None:
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            state.set("gps", int(msg.fix_type) >= 3, f"fix {msg.fix_type}, sats {msg.satellites_visible}")
        elif kind == "SYS_STATUS":
            health = int(msg.onboard_control_sensors_health)
            state.set("prearm", bool(health & PREARM_BIT), f"health 0x{health:08x}")
        elif kind == "LOCAL_POSITION_NED":
            state.set("position", True, f"x {msg.x:.2f} y {msg.y:.2f} z {msg.z:.2f}")

    # --- parameters -----------------------------------------------------------------------------------
    def read_params(self, names: Iterable[str], timeout_s: float = 10.0) -> dict[str, float]:
        """Read parameters over the rig's own link (never the flight or observer link). PX4's integers come
        back as their values (PX4 sends them byte-wise in the float). Raises :class:`SitlError` naming any
        the vehicle did not answer."""
        wanted = list(dict.fromkeys(names))
        values: dict[str, float] = {}
        deadline = time.monotonic() + timeout_s
        while True:  # right after start the SITL may not listen yet: bounded retries
            try:
                link = self._param_link()
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    why = f"its parameter link refused the connection for {timeout_s:.0f} s"
                    raise self._fail(why) from None
                time.sleep(0.2)
        try:
            if link is self._kept_param_link:
                # PX4 broadcasts every PARAM_SET's value on every link, slowly on this one (100 kB/s, one
                # at a time): wait for the backlog to end (2 s without one) so an answer is not an old value.
                quiet_since = time.monotonic()
                while time.monotonic() - quiet_since < 2.0 and time.monotonic() < deadline:
                    if any(m.get_type() == "PARAM_VALUE" for m in link.recv(0.1)):
                        quiet_since = time.monotonic()
            last_ask = 0.0
            settled_at = None  # all answered: listen a second more and keep the latest (a broadcast of an
            # earlier PARAM_SET may still be on its way, and come before the answer)
            while settled_at is None or time.monotonic() < settled_at + 1.0:
                if settled_at is None and len(values) == len(wanted):
                    settled_at = time.monotonic()
                now = time.monotonic()
                if now > deadline and settled_at is None:
                    missing = [n for n in wanted if n not in values]
                    raise self._fail(f"no PARAM_VALUE for {missing} within {timeout_s:.0f} s")
                if now - last_ask >= 1.0:
                    for name in (n for n in wanted if n not in values):
                        link.send(_param_request(self.sysid, 1, name.encode(), -1))
                    last_ask = now
                for msg in link.recv(0.1):
                    if msg.get_type() != "PARAM_VALUE" or msg.get_srcSystem() != self.sysid:
                        continue
                    name = msg.param_id
                    if name in wanted:
                        values[name] = self._param_value(float(msg.param_value), int(msg.param_type))
        finally:
            if link is not self._kept_param_link:
                link.close()
        return values

    def _param_value(self, value: float, param_type: int) -> float:
        return value


_param_request = mavlink2.MAVLink_param_request_read_message


def _killpg(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


def _group_members(pgid: int) -> list[int]:
    """PIDs in process group ``pgid``, zombies left out."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[2]) == pgid:
            members.append(int(entry))
    return members


def _bound_ports(pid: int) -> set[tuple[int, int]]:
    """(port, SOCK_STREAM | SOCK_DGRAM) of the IPv4 sockets process ``pid`` has bound."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        return set()
    bound: set[tuple[int, int]] = set()
    for table, sock_type in (("tcp", socket.SOCK_STREAM), ("udp", socket.SOCK_DGRAM)):
        try:
            lines = Path(f"/proc/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9 and fields[9] in inodes:
                bound.add((int(fields[1].rsplit(":", 1)[1], 16), sock_type))
    return bound


class ArduCopterSitl(Sitl):
    """ArduCopter SITL (built-in ``quad`` model), parameters wiped at start (``-w``), sysid 1."""

    kind = "arducopter"
    lock_kind = "arducopter"
    autopilot = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    INSTANCES = tuple(range(30, 90))
    HOME = "47.3977,8.5456,488,0"
    # asked for on the rig's channel (SERIAL2) only, 4 Hz of vehicle time
    READY_MESSAGES = (
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,
        mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    )
    EKF_NEEDED = (
        mavlink2.EKF_ATTITUDE
        | mavlink2.EKF_VELOCITY_HORIZ
        | mavlink2.EKF_VELOCITY_VERT
        | mavlink2.EKF_POS_HORIZ_ABS
        | mavlink2.EKF_POS_VERT_ABS
    )
    EKF_BAD = mavlink2.EKF_CONST_POS_MODE | mavlink2.EKF_UNINITIALIZED | mavlink2.EKF_GPS_GLITCHING

    def __init__(
        self,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        instances: Iterable[int] | None = None,
        home: str = HOME,
    ) -> None:
        """``home``: "lat,lon,alt_m,heading_deg" (``--home``)."""
        super().__init__(speedup=speedup, params=params, instances=instances)
        self.home = home

    def serial_port(self, serial: int) -> int:
        """TCP port of SERIAL0 / 1 / 2."""
        return {0: 5760, 1: 5762, 2: 5763}[serial] + 10 * self._n()

    @property
    def connection(self) -> str:
        return f"tcp:127.0.0.1:{self.serial_port(0)}"

    @property
    def observer_connection(self) -> str:
        return f"tcp:127.0.0.1:{self.serial_port(1)}"

    @property
    def sysid(self) -> int:
        return 1

    def ports(self, n: int) -> dict[str, tuple[int, int]]:
        tcp, udp = socket.SOCK_STREAM, socket.SOCK_DGRAM
        return {
            "SERIAL0": (5760 + 10 * n, tcp),
            "SERIAL1": (5762 + 10 * n, tcp),
            "SERIAL2": (5763 + 10 * n, tcp),
            "SITL input": (5501 + 10 * n, udp),
        }

    def bound_ports(self, n: int) -> set[tuple[int, int]]:
        return set(self.ports(n).values())

    def _command(self, n: int, workdir: Path) -> tuple[list[str], dict[str, str], Path]:
        defaults = str(SITL_DIR / "ardupilot" / "copter.parm")
        if self.params:
            extra = workdir / "rig.parm"
            extra.write_text("".join(f"{name} {value:.9g}\n" for name, value in self.params.items()))
            defaults += f",{extra}"
        argv = [
            str(sitl_binary(self.kind)),
            "--model", "quad",
            "--speedup", f"{self.speedup:g}",
            "--defaults", defaults,
            f"-I{n}",
            "-w",
            "--home", self.home,
            "--serial0", "tcp:0",
        ]  # fmt: skip
        return argv, dict(os.environ), workdir

    def _ready_conditions(self) -> dict[str, str]:
        return {
            "heartbeat": "a HEARTBEAT from sysid 1 with autopilot 3",
            "gps": "GPS_RAW_INT fix_type >= 3",
            "ekf": "EKF_STATUS_REPORT: attitude, velocities, absolute position, not constant-position mode",
            "position": "LOCAL_POSITION_NED",
            "prearm": "SYS_STATUS pre-arm check healthy (bit 28)",
        }

    def _ready_link(self) -> _Link:
        return _Link.tcp(self.serial_port(2))

    def _interval(self, link: _Link, interval_us: float) -> None:
        for msg_id in self.READY_MESSAGES:
            link.send(
                mavlink2.MAVLink_command_long_message(
                    1, 1, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us, 0, 0, 0, 0, 0
                )
            )

    def _ready_poll(self, link: _Link, state: _ReadyState, *, first: bool) -> None:
        if first or not all(k in state.seen for k in ("gps", "ekf", "prearm", "position")):
            self._interval(link, 250_000)

    def _ready_done(self, link: _Link) -> None:
        self._interval(link, -1)  # leave SERIAL2 as quiet as it started (its stream rates are 0)
        link.recv(0.2)

    def _ready_update(self, msg: Any, state: _ReadyState) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._heartbeat(msg, state)
        elif kind == "EKF_STATUS_REPORT":
            flags = int(msg.flags)
            ok = flags & self.EKF_NEEDED == self.EKF_NEEDED and not flags & self.EKF_BAD
            state.set("ekf", ok, f"flags 0x{flags:04x}")
        else:
            self._common_update(msg, state)

    def _param_link(self) -> _Link:
        return _Link.tcp(self.serial_port(2))


class Px4Sitl(Sitl):
    """PX4 SITL with SIH (airframe 10040 ``sihsim_quadx``), fresh parameters, sysid 1+N. ``lownoise``:
    the build with SIH's IMU noise lowered (``px4_lownoise``); ``speedup``: ``PX4_SIM_SPEED_FACTOR`` (not
    set at 1, where the startup script would otherwise change COM_OF_LOSS_T from its default)."""

    lock_kind = "px4"
    autopilot = mavlink2.MAV_AUTOPILOT_PX4
    # 89 down: the repo's own `gcs sim` tests take the first free instance from 17, 30, 60, 62, 64 up, on
    # 14540+i, 14550+i, 14580+i and 18570+i (a bind test like ours, but no lock)
    INSTANCES = tuple(n for n in range(89, 29, -1) if not (40 <= n < 50 or 60 <= n < 80))
    EST_NEEDED = (
        mavlink2.ESTIMATOR_ATTITUDE
        | mavlink2.ESTIMATOR_VELOCITY_HORIZ
        | mavlink2.ESTIMATOR_VELOCITY_VERT
        | mavlink2.ESTIMATOR_POS_HORIZ_ABS
        | mavlink2.ESTIMATOR_POS_VERT_ABS
    )
    EST_BAD = (
        mavlink2.ESTIMATOR_CONST_POS_MODE | mavlink2.ESTIMATOR_GPS_GLITCH | mavlink2.ESTIMATOR_ACCEL_ERROR
    )

    def __init__(
        self,
        *,
        speedup: float = 1.0,
        lownoise: bool = False,
        params: Mapping[str, float] | None = None,
        instances: Iterable[int] | None = None,
    ) -> None:
        super().__init__(speedup=speedup, params=params, instances=instances)
        self.lownoise = lownoise
        self.kind = "px4_lownoise" if lownoise else "px4"

    @staticmethod
    def link_ports(n: int) -> dict[str, int]:
        return {
            "gcs_local": 18570 + n,
            "gcs_remote": 18670 + n,
            "api_local": 14580 + n,
            "api_remote": 14540 + n,
            "rig_local": 14280 + n,
            "rig_remote": 14030 + n,
        }

    @property
    def connection(self) -> str:
        return f"udpin:127.0.0.1:{self.link_ports(self._n())['api_remote']}"

    @property
    def observer_connection(self) -> str:
        return f"udpin:127.0.0.1:{self.link_ports(self._n())['gcs_remote']}"

    @property
    def sysid(self) -> int:
        return 1 + self._n()

    def ports(self, n: int) -> dict[str, tuple[int, int]]:
        return {name: (port, socket.SOCK_DGRAM) for name, port in self.link_ports(n).items()}

    def bound_ports(self, n: int) -> set[tuple[int, int]]:
        p = self.link_ports(n)
        return {(p[k], socket.SOCK_DGRAM) for k in ("gcs_local", "api_local", "rig_local")}

    def _instance_busy(self, n: int) -> str | None:
        """Someone's px4 -i N (started by hand, not by a rig)."""
        sock_path = f"/tmp/px4-sock-{n}"
        if os.path.exists(sock_path):
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(0.5)
                try:
                    s.connect(sock_path)
                    return f"{sock_path} (a px4 answers)"
                except OSError:
                    pass
        lock_path = f"/tmp/px4_lock-{n}"
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CLOEXEC)
        except OSError:
            return None
        try:
            for lock in (fcntl.flock, fcntl.lockf):  # whichever px4 uses
                try:
                    lock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    return f"{lock_path} (held)"
                lock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)
        return None

    def _cleanup_instance(self, n: int) -> None:
        for path in (f"/tmp/px4-sock-{n}", f"/tmp/px4_lock-{n}"):  # px4 leaves the socket behind
            with contextlib.suppress(OSError):
                os.unlink(path)

    def _command(self, n: int, workdir: Path) -> tuple[list[str], dict[str, str], Path]:
        px4_dir = SITL_DIR / "px4"
        bin_dir, rootfs = workdir / "bin", workdir / "rootfs"
        bin_dir.mkdir()
        rootfs.mkdir()
        (bin_dir / "px4").symlink_to(sitl_binary(self.kind))
        for module in (px4_dir / "modules.txt").read_text().split():
            (bin_dir / f"px4-{module}").symlink_to("px4")
        shutil.copy(px4_dir / "px4-alias.sh", bin_dir / "px4-alias.sh")
        (bin_dir / "px4-rc.mavlink").write_text(self._rc_mavlink(n))
        (bin_dir / "px4-rc.params").write_text(
            "#!/bin/sh\n# written by rig/sitl.py\n"
            + "".join(f"param set {name} {value:.9g}\n" for name, value in self.params.items())
        )
        env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
        env.update(PATH=f"{bin_dir}:{env.get('PATH', '/usr/bin:/bin')}", PX4_SIM_MODEL="sihsim_quadx")
        env["PX4_SIMULATOR"] = "sihsim"
        if self.speedup != 1.0:
            env["PX4_SIM_SPEED_FACTOR"] = f"{self.speedup:g}"
        argv = [str(bin_dir / "px4"), "-d", str(px4_dir / "etc"), "-w", str(rootfs), "-i", str(n)]
        return argv, env, rootfs

    def _rc_mavlink(self, n: int) -> str:
        p = self.link_ports(n)
        gcs = p["gcs_local"]
        streams = [
            ("POSITION_TARGET_LOCAL_NED", 50), ("LOCAL_POSITION_NED", 50), ("GLOBAL_POSITION_INT", 50),
            ("ATTITUDE", 50), ("ATTITUDE_QUATERNION", 50), ("ATTITUDE_TARGET", 50),
            ("SERVO_OUTPUT_RAW_0", 50), ("RC_CHANNELS", 20), ("OPTICAL_FLOW_RAD", 10),
        ]  # fmt: skip
        lines = [
            "#!/bin/sh",
            "# Written by rig/sitl.py in place of etc/init.d-posix/px4-rc.mavlink (found first on PATH):",
            "# the stock GCS and API links with per-instance remote ports, and the rig's own link.",
            "",
            "# GCS link",
            f"mavlink start -x -u {gcs} -r 4000000 -f -o {p['gcs_remote']}",
            *(f"mavlink stream -r {rate} -s {name} -u {gcs}" for name, rate in streams),
            "",
            "# API/Offboard link",
            f"mavlink start -x -u {p['api_local']} -r 4000000 -f -m onboard -o {p['api_remote']}",
            "",
            "# rig link: custom mode (no streams but HEARTBEAT), no forwarding",
            f"mavlink start -x -u {p['rig_local']} -r 100000 -m custom -o {p['rig_remote']}",
            "",
        ]
        return "\n".join(lines)

    def _ready_conditions(self) -> dict[str, str]:
        return {
            "heartbeat": f"a HEARTBEAT from sysid {self.sysid} with autopilot 12",
            "gps": "GPS_RAW_INT fix_type >= 3",
            "ekf": "ESTIMATOR_STATUS: attitude, velocities, absolute position, not constant-position mode",
            "position": "LOCAL_POSITION_NED",
            "prearm": "SYS_STATUS pre-arm check healthy (bit 28)",
        }

    def _ready_link(self) -> _Link:
        """Listen where the API link sends (gcs's port, bound here without SO_REUSEADDR and closed after):
        nothing is sent, so PX4 keeps sending to that port for gcs."""
        return _Link.udp_listen(self.link_ports(self._n())["api_remote"])

    def _ready_update(self, msg: Any, state: _ReadyState) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._heartbeat(msg, state)
        elif kind == "ESTIMATOR_STATUS":
            flags = int(msg.flags)
            ok = flags & self.EST_NEEDED == self.EST_NEEDED and not flags & self.EST_BAD
            state.set("ekf", ok, f"flags 0x{flags:04x}")
        else:
            self._common_update(msg, state)

    def _param_link(self) -> _Link:
        # One socket for the SITL's life: PX4's UDP link answers the first address that spoke to it, so a
        # second read from a new port would go unanswered.
        if self._kept_param_link is None:
            self._kept_param_link = _Link.udp_to(self.link_ports(self._n())["rig_local"])
        return self._kept_param_link

    def _param_value(self, value: float, param_type: int) -> float:
        if param_type in (mavlink2.MAV_PARAM_TYPE_INT32, mavlink2.MAV_PARAM_TYPE_UINT32):
            fmt = "<i" if param_type == mavlink2.MAV_PARAM_TYPE_INT32 else "<I"
            return float(struct.unpack(fmt, struct.pack("<f", value))[0])
        return value
