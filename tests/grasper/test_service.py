"""The grasper over real zenoh sessions on TCP loopback (multicast scouting off).

The service runs in this process (``grasper.service.serve`` on a thread, listening) and the
client is a second session connected to it; one test runs the real command as a subprocess.
Nothing here asserts a duration: waits are for events, with generous deadlines.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from demograsp import keys
from demograsp.camera import CameraIntrinsics
from demograsp.errors import DemoGraspError
from demograsp.protocol import ErrorReport, GraspResult, SceneFrame
from demograsp.transport import make_zenoh_config, open_session
from grasper.feeds import FolderFeed
from grasper.scene import check_depth
from grasper.service import ServeConfig, serve
from tests.grasper.conftest import NO_IK

REPO = Path(__file__).resolve().parents[2]
NS = "graspertest"


def _wait_for(condition, timeout_s: float = 60.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


class Served:
    """``serve`` on a thread listening on a loopback port, and a client session connected to it."""

    def __init__(self, planner, port: int, feed=None, config=None, connect=()):
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.stop = threading.Event()
        self.ready = threading.Event()
        kwargs = {"grasper": config} if config is not None else {}
        self.config = ServeConfig(feed=feed, namespace=NS, **kwargs)
        self.stats = self.config.stats  # live counters
        server_conf = make_zenoh_config(listen=[self.endpoint], connect=list(connect), multicast=False)
        self.thread = threading.Thread(
            target=serve,
            args=(planner, self.config, server_conf),
            kwargs={"stop": self.stop, "on_ready": self.ready.set},
            daemon=True,
        )
        self.thread.start()
        assert self.ready.wait(60), "grasper service did not start"
        self.session = open_session(make_zenoh_config(connect=[self.endpoint, *connect], multicast=False))
        self.results: list[GraspResult] = []
        self.errors: list[ErrorReport] = []
        self.session.declare_subscriber(
            keys.grasps("*", NS), lambda s: self.results.append(GraspResult.from_bytes(s.payload.to_bytes()))
        )
        self.session.declare_subscriber(
            keys.errors("grasper", NS), lambda s: self.errors.append(ErrorReport.from_bytes(s.payload.to_bytes()))
        )
        self.frames = self.session.declare_publisher(
            keys.camera_rgbd("test", NS), congestion_control=zenoh.CongestionControl.BLOCK
        )
        time.sleep(0.5)  # let the subscriptions reach the service before anything is published

    def query(self, payload: bytes, target: str | None = None, timeout: float = 120.0):
        selector = keys.grasp_query(NS) + (f"?target={target}" if target else "")
        replies = list(self.session.get(selector, payload=payload, timeout=timeout))
        assert len(replies) == 1
        return replies[0]

    def close(self) -> None:
        self.session.close()
        self.stop.set()
        self.thread.join(timeout=60)


def _renumbered(frame: SceneFrame, frame_id: int) -> bytes:
    return SceneFrame(
        frame_id, frame.camera_id, frame.rgb, frame.depth, frame.intrinsics, frame.T_base_camera
    ).to_bytes()


@pytest.fixture
def served_planner(planner_factory, free_port):
    served = Served(planner_factory(overrides=NO_IK), free_port)
    yield served
    served.close()


def test_a_frame_in_gives_grasps_out_and_the_query_answers(served_planner, shots):
    served = served_planner
    frame = shots["all"].frame
    served.frames.put(_renumbered(frame, 501))
    _wait_for(lambda: any(r.frame_id == 501 for r in served.results), what="the grasp result of frame 501")
    result = next(r for r in served.results if r.frame_id == 501)
    assert result.camera_id == "test" and {o.name for o in result.objects} == {"block", "duck", "lego", "mug"}

    reply = served.query(_renumbered(frame, 502), target="mug")
    answer = GraspResult.from_bytes(reply.ok.payload.to_bytes())
    assert answer.frame_id == 502 and answer.objects and {o.name for o in answer.objects} == {"mug"}

    reply = served.query(_renumbered(frame, 503), target="teapot")
    report = ErrorReport.from_bytes(reply.err.payload.to_bytes())
    assert report.kind == "not_found" and "teapot" in report.why
    reply = served.query(b"not a message")
    assert ErrorReport.from_bytes(reply.err.payload.to_bytes()).kind == "format"
    _wait_for(lambda: len(served.errors) >= 2, what="the errors/grasper reports of the bad queries")


class _SlowPlanner:
    """Plans nothing, but holds the worker on its first frame until released."""

    version = 7

    def __init__(self):
        self.release = threading.Event()
        self.started = threading.Event()
        self.seen: list[int] = []

    def plan(self, frame, target=None):
        self.seen.append(frame.frame_id)
        self.started.set()
        self.release.wait(60)
        return GraspResult(frame.frame_id, self.version, 0.0, [], frame.camera_id)


def _small_frame(frame_id: int = 1, depth_value: float = 1.0) -> SceneFrame:
    k = CameraIntrinsics.from_fov(64, 48, 58.0)
    depth = np.full((48, 64), depth_value, dtype=np.float32)
    return SceneFrame(frame_id, "test", np.zeros((48, 64, 3), np.uint8), depth, k, np.eye(4))


def test_a_burst_while_busy_is_answered_with_the_newest_frame_only(free_port, shots):
    """40 full-size (2.1 MB) frames: every one arrives (BLOCK, nothing dropped by zenoh), and
    only the first and the newest are planned."""
    slow = _SlowPlanner()
    served = Served(slow, free_port)
    frame = shots["mug"].frame
    try:
        served.frames.put(_renumbered(frame, 1))
        assert slow.started.wait(60), "the first frame never reached the planner"
        for i in range(2, 41):  # 39 frames while the worker is busy with frame 1
            served.frames.put(_renumbered(frame, i))
        _wait_for(lambda: served.stats["received"] == 40, what="the whole burst at the service")
        slow.release.set()
        _wait_for(lambda: any(r.frame_id == 40 for r in served.results), what="the result of the newest frame")
        assert slow.seen == [1, 40], f"planned {slow.seen}: frames 2-39 should have been dropped for newer ones"
    finally:
        slow.release.set()
        served.close()
    assert served.stats["dropped"] == 38 and served.stats["planned"] == 2


def test_a_new_library_version_is_picked_up_without_a_restart(records, shots, free_port, tmp_path):
    from demograsp.config import merge
    from grasper.config import GrasperConfig
    from grasper.planner import GraspPlanner
    from library.store import Library

    config = GrasperConfig.model_validate(
        merge(GrasperConfig().model_dump(), {**NO_IK, "service": {"library_poll_s": 0.2}})
    )
    root = tmp_path / "lib"
    with Library(root) as library:
        library.add(records["block"])
        first = GraspPlanner(library.checkout(library.head_number()), config)
    served = Served(first, free_port, feed=FolderFeed(root, config.service.library_poll_s), config=config)
    try:
        frame = shots["all"].frame
        reply = served.query(_renumbered(frame, 601))
        answer = GraspResult.from_bytes(reply.ok.payload.to_bytes())
        assert answer.library_version == 1 and {o.name for o in answer.objects} == {"block"}
        with Library(root) as library:
            library.add(records["mug"])  # version 2, while the service runs
        versions = []

        def moved_on():
            answer = GraspResult.from_bytes(served.query(_renumbered(frame, 602)).ok.payload.to_bytes())
            versions.append(answer.library_version)
            return answer.library_version == 2 and {o.name for o in answer.objects} == {"block", "mug"}

        _wait_for(moved_on, what="version 2 with the mug")
        assert served.thread.is_alive() and versions[0] in (1, 2)  # the same service, no restart
        assert served.stats["reloads"] == 1
    finally:
        served.close()


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_served_library_is_followed_over_zenoh(records, shots, free_port, tmp_path):
    """No --library: the first version and every later one come from `demograsp library serve`."""
    from demograsp.config import merge
    from grasper.config import GrasperConfig
    from grasper.feeds import RemoteFeed
    from library.remote import RemoteLibrary
    from library.store import Library

    root = tmp_path / "served"
    with Library(root) as library:
        library.add(records["lego"])
    library_endpoint = f"tcp/127.0.0.1:{_free_port()}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    library_proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "library",
            "serve",
            "--library",
            str(root),
            "--namespace",
            NS,
            "--listen",
            library_endpoint,
            "--no-multicast",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert "serving version" in library_proc.stdout.readline()
    config = GrasperConfig.model_validate(merge(GrasperConfig().model_dump(), NO_IK))
    feed = RemoteFeed(tmp_path / "cache", NS, timeout_s=10, resync_s=0.5)
    served = Served(None, free_port, feed=feed, config=config, connect=[library_endpoint])
    try:
        frame = shots["all"].frame

        def answer_names(version):
            reply = served.query(_renumbered(frame, 800 + version))
            if reply.err is not None:  # no version loaded yet
                return None
            answer = GraspResult.from_bytes(reply.ok.payload.to_bytes())
            return {o.name for o in answer.objects} if answer.library_version == version else None

        _wait_for(lambda: answer_names(1) == {"lego"}, what="version 1 from the library service")
        writer = RemoteLibrary(served.session, tmp_path / "writer", NS, timeout_s=30)
        assert writer.add(records["duck"]).number == 2  # through the service: library/events announces it
        _wait_for(lambda: answer_names(2) == {"lego", "duck"}, what="version 2 from library/events")
    finally:
        served.close()
        library_proc.terminate()
        library_proc.wait(timeout=30)


def _malformed(hostile, valid: bytes) -> list[bytes]:
    """Every kind of bad frame named in issue 9, and seeded mutations of a valid one."""
    frame = SceneFrame.from_bytes(valid)

    def with_(depth=None, intrinsics=None, rgb=None):
        return SceneFrame(
            9,
            "test",
            frame.rgb if rgb is None else rgb,
            frame.depth if depth is None else depth,
            intrinsics or frame.intrinsics,
            frame.T_base_camera,
        ).to_bytes()

    k = frame.intrinsics
    bad = [
        with_(depth=np.full_like(frame.depth, np.nan)),
        with_(depth=np.full_like(frame.depth, np.inf)),
        with_(depth=np.zeros_like(frame.depth)),
        with_(depth=-frame.depth),
        with_(intrinsics=CameraIntrinsics(k.width, k.height, 0.0, k.fy, k.cx, k.cy)),
        with_(intrinsics=CameraIntrinsics(k.width, k.height, k.fx, -5.0, k.cx, k.cy)),
        with_(rgb=frame.rgb[:-1]),  # wrong size
        with_(depth=frame.depth[:, :-1]),
        valid[: len(valid) // 2],  # truncated
        valid[:12],
        valid.replace(b'"schema":1', b'"schema":2', 1),  # wrong schema version
        valid.replace(b'"width":64', b'"width":5000', 1),  # oversized image for its arrays
    ]
    rng = np.random.default_rng(3)
    bad += [rng.bytes(int(rng.integers(1, 4000))) for _ in range(100)]  # random bytes
    return bad + hostile(valid, count=2000, seed=11)


def _refused(payload: bytes, config) -> bool:
    try:
        check_depth(SceneFrame.from_bytes(payload), config.scene)
    except DemoGraspError:
        return True
    return False


def test_a_thousand_malformed_frames_are_each_reported_while_good_ones_get_answers(served_planner, hostile, shots):
    served = served_planner
    valid = _small_frame().to_bytes()
    payloads = _malformed(hostile, valid)
    config = served.config.grasper
    expected = [p for p in payloads if _refused(p, config)]
    assert len(expected) >= 1000
    good = shots["mug"].frame
    sent_good = []
    for i, payload in enumerate(expected):
        served.frames.put(payload)
        if i % 50 == 49:  # pace the sender by the reports, so no report queue overflows
            _wait_for(lambda n=i + 1: len(served.errors) >= n, what=f"{i + 1} error reports")
        if i % 250 == 0:  # good frames in between keep getting answers
            sent_good.append(700 + i)
            served.frames.put(_renumbered(good, sent_good[-1]))
            _wait_for(lambda: any(r.frame_id == sent_good[-1] for r in served.results), what="a good frame's result")
    _wait_for(lambda: len(served.errors) >= len(expected), timeout_s=120, what="one error report per bad frame")
    assert len(served.errors) == len(expected)
    assert {e.kind for e in served.errors} <= {"format", "input"}
    served.frames.put(_renumbered(good, 999))
    _wait_for(lambda: any(r.frame_id == 999 for r in served.results), what="the last good frame's result")
    assert any(o.name == "mug" for r in served.results if r.frame_id == 999 for o in r.objects)


def test_the_serve_and_query_commands_over_zenoh(records, shots, free_port, tmp_path):
    """The real commands as subprocesses: serve a library folder, query it with a saved frame."""
    from library.store import Library

    root = tmp_path / "lib"
    with Library(root) as library:
        library.add(records["mug"])
    config = tmp_path / "grasper.toml"
    config.write_text("[grasper.choose]\nik_checks = 0\n")
    frame_file = tmp_path / "mug.frame"
    frame_file.write_bytes(shots["mug"].frame.to_bytes())
    endpoint = f"tcp/127.0.0.1:{free_port}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cli = [sys.executable, "-m", "demograsp.cli", "grasper"]
    common = ["--namespace", NS, "--no-multicast", "--config", str(config)]
    server = subprocess.Popen(
        [*cli, "serve", "--library", str(root), "--listen", endpoint, "--duration", "300", *common],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        line = server.stdout.readline()
        while line and "grasper: ready" not in line:
            line = server.stdout.readline()
        assert "grasper: ready" in line, "grasper serve did not start"
        threading.Thread(target=server.stdout.read, daemon=True).start()
        out = subprocess.run(
            [*cli, "query", "--frame", str(frame_file), "--connect", endpoint, "--json", *common],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        answer = json.loads(out.stdout)
        assert answer["library_version"] == 1 and answer["objects"][0]["name"] == "mug"
        assert len(answer["objects"][0]["T_base_palm"]) == 16
        missing = subprocess.run(
            [*cli, "query", "--frame", str(tmp_path / "nope.frame"), "--connect", endpoint, *common],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert missing.returncode == 2 and "no such file" in missing.stderr
        assert server.poll() is None
    finally:
        server.terminate()
        server.wait(timeout=30)
