"""`demograsp teacher serve` over real zenoh sessions on loopback: chunked uploads, killed uploads,
two clients at once, and malformed requests."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from demograsp import keys
from demograsp.protocol import ErrorReport
from demograsp.transport import make_zenoh_config, open_session
from library.store import Library
from teacher.messages import encode_begin, encode_chunk
from teacher.remote import demonstration_files, upload_and_teach
from tests.teacher.hand_observations import record

NS = "teachtest"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return record(tmp_path_factory.mktemp("demos") / "mug", "mug", "side", 21, 80, write_masks=True)


@pytest.fixture(scope="module")
def top_demo(tmp_path_factory):
    return record(tmp_path_factory.mktemp("demos") / "mug_top", "mug", "top", 22, 80, write_masks=True)


def _drain(proc):
    threading.Thread(target=proc.stdout.read, daemon=True).start()


@pytest.fixture
def teacher(tmp_path, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    lib, work = tmp_path / "lib", tmp_path / "uploads"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "teacher",
            "serve",
            "--library",
            str(lib),
            "--work-dir",
            str(work),
            "--chunk-bytes",
            str(256 * 1024),
            "--upload-timeout",
            "2",
            "--max-queued",
            "1",
            "--listen",
            endpoint,
            "--no-multicast",
            "--namespace",
            NS,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline()
    while line and "teacher: ready" not in line:
        line = proc.stdout.readline()
    assert "teacher: ready" in line, "the teacher service did not start"
    _drain(proc)
    session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
    yield proc, session, lib, work, endpoint
    session.close()
    proc.terminate()
    proc.wait(timeout=30)


def test_a_chunked_upload_is_taught_and_reads_like_a_local_teach(teacher, demo):
    proc, session, lib, work, _ = teacher
    summary = upload_and_teach(demo, "mug", session, NS, masks=True, show=False)
    assert summary["version"] == 1 and summary["name"] == "mug" and summary["mask_source"] == "user"
    assert set(summary) >= {"frames_used", "timings_s", "grasp_kind", "opening_m", "record_id"}
    with Library(lib) as library:
        assert library.checkout().record("mug").grasps[0].kind == summary["grasp_kind"]
    assert not list(work.glob("upload-*"))  # nothing of the upload left behind
    assert proc.poll() is None


def test_an_upload_killed_half_way_leaves_nothing_and_the_teacher_keeps_serving(teacher, demo):
    proc, session, lib, work, endpoint = teacher
    # A client that begins, sends one chunk and is killed.
    client = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"""
import sys, time
from pathlib import Path
from demograsp import keys
from demograsp.transport import make_zenoh_config, open_session
from teacher.messages import decode_reply, encode_begin, encode_chunk
from teacher.remote import demonstration_files
files = demonstration_files(Path({str(demo)!r}), True)
s = open_session(make_zenoh_config(connect=[{endpoint!r}], multicast=False))
key = keys.teach_query({NS!r})
reply = list(s.get(key, payload=encode_begin("mug", [(r, p.stat().st_size) for r, p in files], True), timeout=10))
_, ack = decode_reply(reply[0].ok.payload.to_bytes())
rel, path = files[0]
data = path.read_bytes()
list(s.get(key, payload=encode_chunk(ack["upload_id"], [(rel, 0, len(data))], data), timeout=10))
print("half-way", flush=True)
time.sleep(60)
""",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert "half-way" in client.stdout.readline()
    assert len(list(work.glob("upload-*"))) == 1
    client.kill()
    client.wait()
    deadline = time.monotonic() + 20
    while list(work.glob("upload-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not list(work.glob("upload-*")), "the abandoned upload was not removed"
    assert not lib.exists() or Library(lib).head().number == 0
    assert upload_and_teach(demo, "mug", session, NS, masks=True, show=False)["version"] == 1  # still serving


def test_two_clients_at_once_are_both_taught_one_after_the_other(teacher, demo):
    proc, session, lib, work, endpoint = teacher
    results, errors = [], []

    def client(name):
        s = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
        try:
            results.append(upload_and_teach(demo, name, s, NS, masks=True, show=False))
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)
        finally:
            s.close()

    threads = [threading.Thread(target=client, args=(n,)) for n in ("mug_a", "mug_b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=600)
    assert not errors, errors
    assert sorted(r["version"] for r in results) == [1, 2]
    with Library(lib) as library:
        assert library.checkout().names() == ["mug_a", "mug_b"]


def test_malformed_requests_get_errors_and_the_teacher_keeps_serving(teacher, demo, hostile):
    proc, session, lib, work, _ = teacher
    key = keys.teach_query(NS)
    errors = []
    session.declare_subscriber(keys.errors("teacher", NS), lambda s: errors.append(s.payload.to_bytes()))
    files = demonstration_files(demo, True)
    begin = encode_begin("mug", [(r, p.stat().st_size) for r, p in files], True)
    bad = [
        encode_begin("mug", [("gt/frames.npz", 10)]),  # never gt/
        encode_begin("mug", [("../../etc/passwd", 10), ("intrinsic.json", 1), ("color/000000.png", 1)]),
        encode_begin("bad name", [(r, p.stat().st_size) for r, p in files]),
        encode_chunk("0" * 32, [("color/000000.png", 0, 3)], b"abc"),  # no such upload
        *hostile(begin, count=40),
    ]
    for payload in bad:
        replies = list(session.get(key, payload=payload, timeout=30))
        assert len(replies) == 1 and proc.poll() is None
    refused = [list(session.get(key, payload=p, timeout=30))[0] for p in bad[:4]]
    kinds = [ErrorReport.from_bytes(r.err.payload.to_bytes()).kind for r in refused]
    assert kinds == ["format", "format", "input", "not_found"]
    deadline = time.monotonic() + 10
    while len(errors) < 4 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(errors) >= 4
    summary = upload_and_teach(demo, "mug", session, NS, masks=True, show=False)
    assert summary["version"] == 1
    assert json.dumps(summary)  # JSON-able, as `teach --remote --json` prints it


def test_a_second_demonstration_over_zenoh_adds_a_grasp_to_the_record(teacher, demo, top_demo):
    proc, session, lib, _, _ = teacher
    assert upload_and_teach(demo, "mug", session, NS, masks=True, show=False)["version"] == 1
    second = upload_and_teach(top_demo, "mug", session, NS, masks=True, show=False)
    assert second["version"] == 2 and second["joined_stored_record"]["fitness"] > 0.6
    with Library(lib) as library:
        assert [g.kind for g in library.checkout().record("mug").grasps] == ["side", "top"]
    assert proc.poll() is None


def _start(argv, marker):
    proc = subprocess.Popen(
        [sys.executable, "-m", "demograsp.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    line = proc.stdout.readline()
    while line and marker not in line:
        line = proc.stdout.readline()
    assert marker in line, f"{argv[0]} did not start"
    _drain(proc)
    return proc


def test_a_newly_taught_object_is_grasped_without_a_restart(demo, tmp_path, free_port):
    """Library, grasper and teacher services running: teach over zenoh, the grasper finds it on the next frames."""
    from demograsp.protocol import GraspResult
    from sim.world.world import SimWorld, WorldConfig

    endpoint = f"tcp/127.0.0.1:{free_port}"
    common = ["--no-multicast", "--namespace", NS]
    procs = [
        _start(
            ["library", "serve", "--library", str(tmp_path / "lib"), "--listen", endpoint, *common], "serving version"
        )
    ]
    try:
        procs.append(
            _start(
                ["grasper", "serve", "--connect", endpoint, "--cache", str(tmp_path / "gcache"), *common],
                "grasper: ready",
            )
        )
        procs.append(
            _start(
                [
                    "teacher",
                    "serve",
                    "--connect",
                    endpoint,
                    "--cache",
                    str(tmp_path / "tcache"),
                    "--work-dir",
                    str(tmp_path / "uploads"),
                    *common,
                ],
                "teacher: ready",
            )
        )
        frames = []
        for seed in (3, 4, 5):
            with SimWorld.create(WorldConfig(objects=["mug"], seed=seed, area=1)) as world:
                frames.append(world.capture().to_bytes())
        session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
        try:

            def ask(frame):
                deadline = time.monotonic() + 60  # the peers find each other through the library's endpoint
                while True:
                    replies = list(session.get(keys.grasp_query(NS), payload=frame, timeout=30))
                    if replies and replies[0].ok is not None:
                        return GraspResult.from_bytes(replies[0].ok.payload.to_bytes())
                    if replies:  # only "busy" (no library version yet) may be waited out
                        assert ErrorReport.from_bytes(replies[0].err.payload.to_bytes()).kind == "busy"
                    assert time.monotonic() < deadline, "the grasper never answered with a result"
                    time.sleep(0.2)

            assert [o.name for o in ask(frames[0]).objects] == []  # nothing taught yet
            summary = upload_and_teach(demo, "mug", session, NS, masks=True, show=False)
            taught_at = time.monotonic()
            assert summary["version"] == 1
            deadline = taught_at + 60
            result = ask(frames[0])
            while result.library_version != 1 and time.monotonic() < deadline:
                time.sleep(0.2)
                result = ask(frames[0])
            assert result.library_version == 1, "the grasper did not pick up the new version"
            # a record fused from one short demonstration (no completion) is not found in every
            # scene (benchmarks/grasper_bench.py measures how often): in one of three here
            results = [result] + [ask(frame) for frame in frames[1:]]
            assert all(r.library_version == 1 for r in results)
            assert any("mug" in [o.name for o in r.objects] for r in results)
            assert all(p.poll() is None for p in procs)
        finally:
            session.close()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
