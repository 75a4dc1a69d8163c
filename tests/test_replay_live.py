"""Live replay: the server binds 127.0.0.1 only, streams the scene, and leaves nothing behind."""

from __future__ import annotations

import asyncio
import io
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from replay_helpers import synthetic_run

from stsmc_pin.replay import LoopbackServer, ReplayError, play_live
from stsmc_pin.robot import RobotModel

#: Long enough for a slow, loaded machine to import pinocchio and start; a hang guard only.
PROCESS_WAIT = 300.0


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on, read from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        match = re.fullmatch(r"socket:\[(\d+)\]", target)
        if match:
            inodes.add(match.group(1))
    found = []
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # 0A: LISTEN
                address, port = local.split(":")
                assert len(address) == width
                found.append((_decode_address(address), int(port, 16)))
    return found


def _decode_address(hex_address: str) -> str:
    raw = bytes.fromhex(hex_address)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    # /proc/net/tcp6 stores four little-endian 32-bit words.
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def port_is_listening(port: int) -> bool:
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and int(fields[1].split(":")[1], 16) == port:
                return True
    return False


def _port(url: str) -> int:
    match = re.search(r":(\d+)(/|$)", url)
    assert match, url
    return int(match.group(1))


def test_proc_reader_sees_an_all_interfaces_socket() -> None:
    """Control for the checks below: a socket on 0.0.0.0 is reported as such."""
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        s.listen()
        assert ("0.0.0.0", s.getsockname()[1]) in listening_sockets(os.getpid())


def test_server_listens_on_loopback_only_and_closes() -> None:
    with LoopbackServer() as server:
        sockets = listening_sockets(os.getpid())
        ports = {_port(server.web_url), _port(server.zmq_url)}
        assert ports <= {p for _, p in sockets}
        assert all(address == "127.0.0.1" for address, _ in sockets), sockets
        with urllib.request.urlopen(server.web_url, timeout=10) as page:
            assert b"main.min.js" in page.read()
    assert not [p for p in ports if port_is_listening(p)], ports


def test_live_scene_reaches_a_browser_connection(two_link: RobotModel) -> None:
    """A WebSocket client (what the viewer page opens) receives the whole animation."""
    import tornado.websocket

    run = synthetic_run(two_link, duration=2.0)
    with LoopbackServer() as server:
        url = play_live(run, zmq_url=server.zmq_url, out=open(os.devnull, "w"))  # noqa: SIM115
        assert url == server.web_url

        async def receive() -> list[dict]:
            ws_url = f"ws://127.0.0.1:{_port(server.web_url)}/"
            conn = await tornado.websocket.websocket_connect(ws_url)
            messages: list[dict] = []
            # Until the animation and every object (5 visuals, 2 paths, marker) arrived.
            while not (
                any(m["type"] == "set_animation" for m in messages)
                and sum(m["type"] == "set_object" for m in messages) >= 8
            ):
                data = await asyncio.wait_for(conn.read_message(), 10.0)
                assert data is not None, "server closed the connection"
                messages.append(umsgpack.unpackb(data))
            conn.close()
            return messages

        messages = asyncio.run(receive())
    animation = next(m for m in messages if m["type"] == "set_animation")
    track = animation["animations"][0]["clip"]["tracks"][0]
    # Frame times as a float32 array (msgpack extension 0x17): 2 s at 30 fps.
    assert track["times"].type == 0x17
    times = np.frombuffer(track["times"].data, dtype=np.float32)
    assert times.tolist() == list(range(61))


class _SocketsWhenServing(io.StringIO):
    """Where ``play_live`` prints its URL: samples this process's sockets as the URL comes.

    The URL is printed once the server is up and the scene sent, and the
    server then serves on: the sample is taken while it surely serves,
    however slow the set-up.
    """

    def __init__(self) -> None:
        super().__init__()
        self.sockets: list[list[tuple[str, int]]] = []

    def write(self, text: str) -> int:
        if "http://" in text:
            self.sockets.append(listening_sockets(os.getpid()))
        return super().write(text)


def test_play_live_serves_for_a_while_then_closes(two_link: RobotModel) -> None:
    run = synthetic_run(two_link, duration=1.0)
    out = _SocketsWhenServing()
    url = play_live(run, serve_for=1.0, out=out)
    assert len(out.sockets) == 1 and url in out.getvalue()
    # While serving: loopback only; once play_live returns, closed.
    seen = out.sockets[0]
    assert _port(url) in {p for _, p in seen}
    assert all(address == "127.0.0.1" for address, _ in seen), seen
    assert not [p for _, p in seen if port_is_listening(p)]


def test_unanswered_zmq_url_fails_within_the_timeout(two_link: RobotModel) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nothing listens there
    run = synthetic_run(two_link, duration=0.5)
    outcome: list[BaseException] = []

    def attempt() -> None:
        try:
            play_live(run, zmq_url=f"tcp://127.0.0.1:{port}", timeout=0.5)
        except BaseException as exc:
            outcome.append(exc)

    worker = threading.Thread(target=attempt, daemon=True)
    worker.start()
    worker.join(PROCESS_WAIT)  # a hang guard, not a speed test
    assert not worker.is_alive(), "play_live hung on a server that does not answer"
    assert len(outcome) == 1 and isinstance(outcome[0], ReplayError)
    assert f"127.0.0.1:{port}" in str(outcome[0]) and "0.5 s" in str(outcome[0])


_LIVE_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from replay_helpers import synthetic_run
from stsmc_pin.replay import play_live
from stsmc_pin.robot import RobotModel
play_live(synthetic_run(RobotModel.default(), duration=2.0))
print("play_live returned", flush=True)
"""


def _start(args: list[str]) -> subprocess.Popen[str]:
    # Own session, so the test can prove afterwards that its whole group is gone.
    return subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_for_url(proc: subprocess.Popen[str]) -> tuple[str, str]:
    """The URL the process prints, and its output up to that line."""
    assert proc.stdout is not None
    lines = []
    timer = threading.Timer(PROCESS_WAIT, proc.kill)
    timer.start()
    try:
        for line in proc.stdout:
            lines.append(line)
            match = re.search(r"http://\S+", line)
            if match:
                return match.group(0), "".join(lines)
    finally:
        timer.cancel()
    raise AssertionError(f"no URL printed: {lines} {proc.stderr.read() if proc.stderr else ''}")


def check_live_process(proc: subprocess.Popen[str], sig: int, status: int = 0) -> str:
    """Loopback-only while serving; after ``sig`` it exits with ``status`` and its ports close."""
    try:
        url, printed = _wait_for_url(proc)
        sockets = listening_sockets(proc.pid)
        assert len(sockets) == 2, sockets  # the web server and the zmq socket
        assert all(address == "127.0.0.1" for address, _ in sockets), sockets
        assert _port(url) in {p for _, p in sockets}
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=PROCESS_WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == status, err
    assert "Traceback" not in err
    assert not any(port_is_listening(p) for _, p in sockets)
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)  # no process of its session is left
    return printed + out


def test_play_live_process_cleans_up_on_sigterm() -> None:
    tests = str(Path(__file__).parent)
    proc = _start([sys.executable, "-c", _LIVE_SCRIPT.format(tests=tests)])
    out = check_live_process(proc, signal.SIGTERM)
    assert "play_live returned" in out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_live_cleans_up_on_signal(sig: int, tmp_path: Path, two_link: RobotModel) -> None:
    run = synthetic_run(two_link, duration=2.0).save(tmp_path / "run.npz")
    proc = _start([sys.executable, "-m", "stsmc_pin.cli", "replay", str(run), "--live"])
    # The command reports how it ended, as a shell does: 130 after Ctrl-C, 143 after SIGTERM.
    out = check_live_process(proc, sig, status=128 + sig)
    assert "61 frames" in out


# ------------------------------------------- hostile peers (issue 17, cases 7 and 9)


def _http_status(port: int, host: str, path: str = "/static/", upgrade: bool = False) -> int:
    """Status of a GET to 127.0.0.1:port with the ``Host`` header given."""
    import http.client

    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    headers = {"Host": host}
    if upgrade:
        headers.update(
            {
                "Upgrade": "websocket",
                "Connection": "Upgrade",
                "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                "Sec-WebSocket-Version": "13",
            }
        )
    conn.request("GET", path, headers=headers)
    status = conn.getresponse().status
    conn.close()
    return status


def test_live_viewer_refuses_a_foreign_host_header() -> None:
    """DNS rebinding: a page from evil.example rebound to 127.0.0.1 sends its own Host."""
    with LoopbackServer() as server:
        port = _port(server.web_url)
        for host in (f"127.0.0.1:{port}", f"localhost:{port}"):
            assert _http_status(port, host) == 200
            assert _http_status(port, host, "/", upgrade=True) == 101
        for host in (f"evil.example:{port}", "evil.example", f"127.0.0.1:{port + 1}"):
            assert _http_status(port, host) == 403
            assert _http_status(port, host, "/", upgrade=True) == 403


def test_the_zmq_socket_listens_on_loopback_only() -> None:
    with LoopbackServer() as server:
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
        port = _port(server.zmq_url)
        assert ("127.0.0.1", port) in listening_sockets(os.getpid())


@pytest.mark.parametrize(
    "url", ["tcp://*:6000", "tcp://127.0.0.1", "tcp://127.0.0.1:99999", "tcp://h:1\n", "ws://x:1"]
)
def test_unusable_zmq_urls_are_one_line_errors(
    url: str, tmp_path: Path, two_link: RobotModel, capsys: pytest.CaptureFixture[str]
) -> None:
    from stsmc_pin.cli import main

    run = synthetic_run(two_link, duration=0.2).save(tmp_path / "run.npz")
    assert main(["replay", str(run), "--live", "--zmq-url", url, "--timeout", "0.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "zmq_url: expected tcp://HOST:PORT" in err


class _FakeServer:
    """A zmq REP socket on 127.0.0.1 that answers every request with ``reply``."""

    def __init__(self, reply: bytes) -> None:
        import zmq

        self.socket = zmq.Context.instance().socket(zmq.REP)
        self.socket.setsockopt(zmq.LINGER, 0)
        port = self.socket.bind_to_random_port("tcp://127.0.0.1")
        self.url = f"tcp://127.0.0.1:{port}"
        self.reply = reply
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while self.socket.poll(5000):
            self.socket.recv_multipart()
            self.socket.send(self.reply)

    def close(self) -> None:
        self.thread.join(10)
        self.socket.close(linger=0)


@pytest.mark.parametrize(
    "reply", [b"\xff\xfe not utf-8", b"http://127.0.0.1:7000/static/\x1b[2J\x1b[31mOWNED", b"ok\n"]
)
def test_a_hostile_server_reply_is_one_escaped_line(
    reply: bytes, tmp_path: Path, two_link: RobotModel, capsys: pytest.CaptureFixture[str]
) -> None:
    from stsmc_pin.cli import main

    run = synthetic_run(two_link, duration=0.2).save(tmp_path / "run.npz")
    server = _FakeServer(reply)
    try:
        code = main(["replay", str(run), "--live", "--zmq-url", server.url, "--timeout", "2"])
    finally:
        server.close()
    captured = capsys.readouterr()
    assert code == 2
    assert captured.err.count("\n") == 1 and "not the http:// address of its page" in captured.err
    assert "\x1b" not in captured.err + captured.out and "Traceback" not in captured.err
