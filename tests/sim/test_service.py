"""`demograsp sim serve` as a real subprocess over zenoh on TCP loopback.

The client side plays a grasper: it receives scene frames, sends grasp commands and must
get an error reply (and an ``errors/sim`` report) for a malformed one, with the service
still answering afterwards. The valid command uses an oracle grasp computed in the test
from the same seeded scene (ground truth is allowed in tests, never in the services).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from demograsp import keys
from demograsp.protocol import ErrorReport, GraspCommand, GraspOutcome, SceneFrame
from demograsp.transport import make_zenoh_config, open_session


@pytest.fixture
def sim_service(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "demograsp.cli", "sim", "serve", "--objects", "block", "--seed", "3",
         "--area", "1", "--image-scale", "0.25", "--rate", "5", "--keep-scene", "--duration", "240",
         "--listen", endpoint, "--no-multicast"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    while line and "sim: ready" not in line:
        line = proc.stdout.readline()
    assert "sim: ready" in line, "sim service did not start"
    session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
    yield proc, session
    session.close()
    proc.terminate()
    proc.wait(timeout=20)


def _query(session, payload: bytes, timeout=120.0):
    replies = list(session.get(keys.sim_command(), payload=payload, timeout=timeout))
    assert len(replies) == 1
    return replies[0]


def test_frames_errors_and_grasp_over_zenoh(sim_service):
    proc, session = sim_service
    frames, errors = [], []
    session.declare_subscriber(keys.camera_rgbd("head"), lambda s: frames.append(s.payload.to_bytes()))
    session.declare_subscriber(keys.errors("sim"), lambda s: errors.append(s.payload.to_bytes()))
    deadline = time.monotonic() + 30
    while not frames and time.monotonic() < deadline:
        time.sleep(0.05)
    frame = SceneFrame.from_bytes(frames[0])
    assert frame.rgb.shape == (120, 160, 3) and frame.depth_unit == "m"
    assert (frame.depth_m() > 0).mean() > 0.5
    assert frame.T_base_camera[2, 3] > 0.8  # head camera above the table, base frame

    reply = _query(session, b"not a message")
    assert reply.err is not None
    assert "bad magic" in ErrorReport.from_bytes(reply.err.payload.to_bytes()).why
    time.sleep(0.3)
    assert errors and "bad magic" in ErrorReport.from_bytes(errors[0]).why

    reply = _query(session, GraspCommand("teapot", [np.eye(4)], [0.05]).to_bytes())
    assert "not in the scene" in ErrorReport.from_bytes(reply.err.payload.to_bytes()).why

    # A real grasp: oracle candidates from the same seeded scene, sent in the base frame.
    from sim.world.objects import resolve_object
    from sim.evaluation.oracle import oracle_grasps
    from sim.world.scene import build_scene, create_world

    import pybullet as p

    client = create_world()
    scene = build_scene(client, [resolve_object("block")], seed=3, area=1)
    candidates = oracle_grasps(scene, "block")
    p.disconnect(client)
    command = GraspCommand("block", [c.T_world_palm for c in candidates], [c.opening_m for c in candidates], 1)
    outcome = GraspOutcome.from_bytes(_query(session, command.to_bytes()).ok.payload.to_bytes())
    assert outcome.command_id == 1 and outcome.planning_attempts >= 1
    assert outcome.success, outcome.reason
    assert proc.poll() is None  # still serving
