"""What gcs fly says as it goes (gcs.cli.fly.Progress, gcs.progress) and gcs sim's start-up banner."""

from __future__ import annotations

import io

import pytest

from gcs.cli.fly import Progress
from gcs.cli.sim import banner
from gcs.progress import phase_line


def test_a_phase_line_has_its_name_duration_and_result() -> None:
    assert phase_line("connect", 0.0213, "PX4, system 1") == "connect              0.02 s  PX4, system 1"
    assert phase_line("arm", 1.5, "refused", failed=True) == "arm               FAILED after 1.50 s  refused"


def test_on_a_terminal_the_live_line_is_rewritten_and_phase_lines_stay() -> None:
    out = io.StringIO()
    p = Progress(out, tty=True)
    p.status("ready: alt 0.00 m")
    p.status("ready: alt 0.01 m")
    p.phase("ready                1.00 s")
    p.status("t=  1.00s")
    p.clear()
    text = out.getvalue()
    want = ["\r\033[Kready: alt 0.00 m", "\r\033[Kready: alt 0.01 m", "\r\033[Kready                1.00 s\n",
            "\r\033[Kt=  1.00s", "\r\033[K"]  # fmt: skip
    assert text == "".join(want)


def test_through_a_pipe_each_phase_is_a_line_and_the_live_line_once_a_second(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [100.0]
    monkeypatch.setattr("gcs.cli.fly.time.monotonic", lambda: now[0])
    out = io.StringIO()
    p = Progress(out, tty=False)
    for k in range(50):  # 5 s of status lines at 10 Hz
        now[0] = 100.0 + k / 10
        p.status(f"t={k / 10:.1f}")
    p.phase("trajectory          12.00 s")
    p.status("right behind the phase line: not printed")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[:-1] == ["t=0.0", "t=1.0", "t=2.0", "t=3.0", "t=4.0"]
    assert lines[-1] == "trajectory          12.00 s"


def test_quiet_says_nothing() -> None:
    out = io.StringIO()
    p = Progress(out, tty=True, quiet=True)
    p.status("x")
    p.phase("y")
    p.clear()
    assert out.getvalue() == ""


@pytest.mark.parametrize(
    ("instance", "api", "gcs_port", "sysid"), [(0, 14540, 14550, 1), (3, 14543, 14553, 4)]
)
def test_the_sim_banner_names_px4s_ports_and_each_tools_connection(
    instance: int, api: int, gcs_port: int, sysid: int
) -> None:
    # PX4 SITL's port plan (docs: instance i sends to 14540+i and 14550+i, listens on 14580+i, 18570+i)
    text = banner(instance, "127.0.0.1", lockstep=False, speed=2.0)
    assert f"system id {sysid}" in text
    assert f"gcs fly MISSION --connect udpin:127.0.0.1:{api}" in text
    assert f"udpin://0.0.0.0:{api}" in text
    assert f"mavproxy.py --master=udpin:127.0.0.1:{gcs_port}" in text
    assert f"listens on {14580 + instance}" in text
    assert f"listens on {18570 + instance}" in text
    assert "2x real time" in text
    assert ("connects by itself" in text) == (gcs_port == 14550)
