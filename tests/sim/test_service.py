"""`demograsp sim serve` as a real subprocess over zenoh on TCP loopback.

The client side plays a grasper: it receives scene frames, sends grasp commands and must
get an error reply (and an ``errors/sim`` report) for a malformed one, with the service
still answering afterwards. The valid command uses an oracle grasp computed in the test
from the same seeded scene (ground truth is allowed in tests, never in the services).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from demograsp import keys
from demograsp.protocol import ErrorReport, GraspCommand, GraspOutcome, SceneFrame
from demograsp.transport import make_zenoh_config, open_session


def _wait_for(condition, timeout_s: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _start(endpoint: str, extra=(), config_file=None) -> subprocess.Popen:
    argv = [
        sys.executable,
        "-m",
        "demograsp.cli",
        "sim",
        "serve",
        "--objects",
        "block",
        "--seed",
        "3",
        "--area",
        "1",
        "--image-scale",
        "0.25",
        "--rate",
        "5",
        "--keep-scene",
        "--duration",
        "300",
        "--listen",
        endpoint,
        "--no-multicast",
        *extra,
    ]
    if config_file is not None:
        argv += ["--config", str(config_file)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    while line and "sim: ready" not in line:
        line = proc.stdout.readline()
    assert "sim: ready" in line, "sim service did not start"
    threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep its pipe drained
    return proc


@pytest.fixture
def sim_service(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    proc = _start(endpoint)
    session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
    yield proc, session
    session.close()
    proc.terminate()
    proc.wait(timeout=20)


def _query(session, payload: bytes, timeout=120.0):
    replies = list(session.get(keys.sim_command(), payload=payload, timeout=timeout))
    assert len(replies) == 1
    return replies[0]


def _oracle_command(command_id: int = 1) -> GraspCommand:
    """Oracle candidates of the service's seeded scene (block, seed 3, area 1), base frame = world frame."""
    import pybullet as p

    from sim.evaluation.oracle import oracle_grasps
    from sim.world.objects import resolve_object
    from sim.world.scene import build_scene, create_world

    client = create_world()
    try:
        scene = build_scene(client, [resolve_object("block")], seed=3, area=1)
        candidates = oracle_grasps(scene, "block")
    finally:
        p.disconnect(client)
    return GraspCommand("block", [c.T_world_palm for c in candidates], [c.opening_m for c in candidates], command_id)


def test_frames_errors_and_grasp_over_zenoh(sim_service):
    proc, session = sim_service
    frames, errors = [], []
    session.declare_subscriber(keys.camera_rgbd("head"), lambda s: frames.append(s.payload.to_bytes()))
    session.declare_subscriber(keys.errors("sim"), lambda s: errors.append(s.payload.to_bytes()))
    _wait_for(lambda: frames, what="a camera frame")
    frame = SceneFrame.from_bytes(frames[0])
    assert frame.rgb.shape == (120, 160, 3) and frame.depth_unit == "m"
    assert frame.intrinsics.width == 160 and frame.intrinsics.fx > 0
    assert (frame.depth_m() > 0).mean() > 0.5
    assert frame.T_base_camera[2, 3] > 0.8  # head camera above the table, base frame

    reply = _query(session, b"not a message")
    assert reply.err is not None
    report = ErrorReport.from_bytes(reply.err.payload.to_bytes())
    assert "bad magic" in report.why and report.kind == "format"
    _wait_for(lambda: errors, what="the errors/sim report")
    assert "bad magic" in ErrorReport.from_bytes(errors[0]).why

    reply = _query(session, GraspCommand("teapot", [np.eye(4)], [0.05]).to_bytes())
    assert "not in the scene" in ErrorReport.from_bytes(reply.err.payload.to_bytes()).why

    mirrored = np.diag([1.0, 1.0, -1.0, 1.0])
    reply = _query(session, GraspCommand("block", [mirrored], [0.05]).to_bytes())
    assert "mirror image" in ErrorReport.from_bytes(reply.err.payload.to_bytes()).why

    outcome = GraspOutcome.from_bytes(_query(session, _oracle_command(1).to_bytes()).ok.payload.to_bytes())
    assert outcome.command_id == 1 and outcome.planning_attempts >= 1
    assert outcome.success, (outcome.reason, outcome.detail)
    assert proc.poll() is None  # still serving


def test_hostile_payloads_never_take_the_service_down(sim_service, hostile):
    """The crafted headers that once killed the service, and mutated commands: each gets an
    error reply, then a good command is still executed."""
    proc, session = sim_service
    valid = GraspCommand("block", [np.eye(4)], [0.05], 9).to_bytes()
    refused = 0
    for payload in hostile(valid, count=120):
        replies = list(session.get(keys.sim_command(), payload=payload, timeout=60))
        assert len(replies) == 1 and proc.poll() is None
        refused += replies[0].err is not None
    assert refused >= 120  # at most a few mutations stay valid (then they are executed, also fine)
    outcome = GraspOutcome.from_bytes(_query(session, _oracle_command(2).to_bytes()).ok.payload.to_bytes())
    assert outcome.command_id == 2 and outcome.success, (outcome.reason, outcome.detail)


def test_a_long_command_is_cut_by_the_planning_budget_and_frames_keep_coming(free_port, tmp_path):
    """256 unreachable candidates once held the sim for minutes with no frames published."""
    endpoint = f"tcp/127.0.0.1:{free_port}"
    config = tmp_path / "sim.toml"
    config.write_text("[sim.grasping]\nmax_planning_s = 3.0\n")
    proc = _start(endpoint, config_file=config)
    session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
    try:
        frames = []
        session.declare_subscriber(keys.camera_rgbd("head"), lambda s: frames.append(time.monotonic()))
        _wait_for(lambda: frames, what="a camera frame")
        far = np.eye(4)
        far[:3, 3] = [5.0, 0.0, 2.0]  # 5 m away: no configuration reaches it
        command = GraspCommand("block", [far] * GraspCommand.MAX_CANDIDATES, [0.05] * GraspCommand.MAX_CANDIDATES, 3)
        sent = time.monotonic()
        outcome = GraspOutcome.from_bytes(_query(session, command.to_bytes()).ok.payload.to_bytes())
        answered = time.monotonic()
        assert not outcome.success and outcome.reason == "unreachable"
        assert outcome.planning_attempts < GraspCommand.MAX_CANDIDATES
        assert "planning budget" in outcome.detail
        assert any(sent < t < answered for t in frames), "no frame was published while the command was planned"
        assert proc.poll() is None
    finally:
        session.close()
        proc.terminate()
        proc.wait(timeout=20)
