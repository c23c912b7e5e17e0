"""The library over zenoh: a served library, remote readers, events, incremental fetch, bad queries.

The server is the real command (``demograsp library serve``) in a subprocess; the reader is
this process; they talk over TCP on loopback with multicast scouting off.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from demograsp.errors import FormatError, NotFoundError
from demograsp.protocol.messages import ErrorReport
from demograsp.transport import make_zenoh_config
from library.codecs import canonical_json
from library.keys import LibraryKeys
from library.manifest import ManifestRoot, shard_of
from library.messages import decode_blob, encode_bundle
from library.record_codec import encode_record, record_blob_hashes
from library.remote import RemoteLibrary, ServiceError
from library.service import LibraryService
from library.store import Library

REPO = Path(__file__).resolve().parents[2]


def zenoh_config(listen=(), connect=()):
    """Peer config on loopback with multicast scouting off (as zenoh-python's own tests do)."""
    return make_zenoh_config(connect=list(connect), listen=list(listen), multicast=False)


NS = "libtest"


def _start_service(root: Path, port: int) -> subprocess.Popen:
    """``demograsp library serve`` on tcp/127.0.0.1:<port>, once it says it is serving."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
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
            f"tcp/127.0.0.1:{port}",
            "--no-multicast",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )
    line = proc.stdout.readline()
    assert "serving version" in line, proc.stderr.read() if proc.poll() is not None else line
    return proc


def _stop_service(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        assert proc.wait(timeout=20) == 0
    finally:
        proc.kill()


@pytest.fixture
def served(tmp_path, free_port, make_record):
    """``demograsp library serve`` on tcp/127.0.0.1:<port> over a library holding 'mug' (version 1)."""
    root = tmp_path / "served"
    with Library(root) as lib:
        lib.add(make_record("mug", 1))
    proc = _start_service(root, free_port)
    yield root, free_port
    _stop_service(proc)


@pytest.fixture
def reader_session(served):
    _, port = served
    with zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{port}"])) as session:
        yield session


def _remote(session, tmp_path, name="cache"):
    remote = RemoteLibrary(session, tmp_path / name, NS, timeout_s=10)
    deadline = time.time() + 10
    while True:  # the TCP link may need a moment after the session opens
        try:
            remote.sync()
            return remote
        except NotFoundError:
            if time.time() > deadline:
                raise
            time.sleep(0.2)


def test_remote_reader_follows_events_and_fetches_only_new_blobs(
    served, reader_session, tmp_path, make_record, make_grasp
):
    root, _ = served
    remote = _remote(reader_session, tmp_path)
    assert remote.number == 1 and remote.view().names() == ["mug"]
    first = set(remote.cache.hashes())
    remote.follow()
    try:
        # A writer beside the service (here: this process on the library folder) teaches
        # the known object a second grasp; the service sees the commit and publishes an event.
        with Library(root) as lib:
            v2 = lib.add(dataclasses.replace(make_record("mug", 1), grasps=(make_grasp(42, "top"),)))
            new_doc = lib.checkout(2).document("mug")
            rid2 = lib.checkout(2).record_id("mug")
            mug_shard = ManifestRoot.from_bytes(lib.blobs.get(v2.hash)).shards[shard_of("mug")]
        assert remote.wait_for(2, timeout_s=15), remote.last_error
        assert remote.view().hash == v2.hash
        fetched = set(remote.cache.hashes()) - first
        # Exactly: the new manifest root, mug's manifest shard, the merged record document,
        # the new hand's arrays and mesh.
        new_hand = {new_doc["grasps"][1]["hand"]["arrays"]["sha256"], new_doc["grasps"][1]["hand"]["mesh"]["sha256"]}
        assert fetched == {v2.hash, mug_shard, rid2} | new_hand
        assert set(record_blob_hashes(new_doc)) - new_hand <= first  # geometry not fetched again
        assert [g.kind for g in remote.record("mug").grasps] == ["side", "top"]

        # A second reader (its own cache) and writes through the service's add queryable.
        other = _remote(reader_session, tmp_path, "cache2")
        v3 = other.add(make_record("drill", 2), message="taught over zenoh")
        assert v3.number == 3 and v3.op == "add" and v3.change["message"] == "taught over zenoh"
        assert remote.wait_for(3, timeout_s=15)
        assert remote.view().names() == ["drill", "mug"]
        assert other.sync().number == 3 and len(other.log()) == 4
        # Old versions stay readable remotely too.
        assert RemoteLibrary(reader_session, tmp_path / "cache3", NS).sync(number=1).number == 1
    finally:
        remote.close()


def test_reader_never_sees_a_partial_version(served, reader_session, tmp_path, make_record):
    root, _ = served
    remote = _remote(reader_session, tmp_path)
    remote.follow()
    seen, stop = [], threading.Event()

    def watch():
        while not stop.is_set():
            view = remote.view()
            seen.append((view.number, len(view), all(r.grasps for r in view.records())))

    t = threading.Thread(target=watch)
    t.start()
    try:
        with Library(root) as lib:
            for i in range(5):
                lib.add(make_record(f"obj{i}", 10 + i, n_points=2000))
        assert remote.wait_for(6, timeout_s=20)
    finally:
        stop.set()
        t.join()
        remote.close()
    # Version k holds exactly k records: any mix would be a partially switched version.
    assert {(number, count) for number, count, _ in seen} <= {(k, k) for k in range(1, 7)}
    assert len({number for number, _, _ in seen}) >= 2 and remote.view().number == 6
    assert all(ok for _, _, ok in seen)


def test_malformed_queries_get_error_replies_and_service_keeps_running(served, reader_session, tmp_path, make_record):
    errors = []
    sub = reader_session.declare_subscriber(
        f"demograsp/{NS}/errors/library", lambda s: errors.append(ErrorReport.from_bytes(s.payload.to_bytes()))
    )
    remote = _remote(reader_session, tmp_path)
    base = f"demograsp/{NS}/library"
    bad = {
        f"{base}/blobs/not-a-hash": ("input", "expected 64 lowercase hex"),
        f"{base}/blobs/{'0' * 64}": ("not_found", "is missing"),
        f"{base}/records/..": ("input", "object name"),
        f"{base}/records/mug?version=x": ("input", "version="),
        f"{base}/manifests/77": ("not_found", "does not exist"),
    }
    for selector, (kind, match) in bad.items():
        report = _refusal(reader_session, selector)
        assert report.kind == kind and match in report.why, (selector, report)
    report = _refusal(reader_session, f"{base}/add", b"\x00garbage")
    assert report.kind == "format" and "bad magic" in report.why
    enc = encode_record(make_record("x", 3))
    tampered = dict(enc.blobs)
    tampered.pop(next(iter(tampered)))  # a bundle missing a blob
    report = _refusal(reader_session, f"{base}/add", encode_bundle(enc.document_bytes, tampered))
    assert report.kind == "format" and "lacks blob" in report.why
    evil = dict(enc.document, name="../../etc")  # a peer that skips validation
    report = _refusal(reader_session, f"{base}/add", encode_bundle(canonical_json(evil), enc.blobs))
    assert report.kind == "format" and "object name '../../etc'" in report.why
    broken = dict(enc.document)
    broken.pop("grasps")
    report = _refusal(reader_session, f"{base}/add", encode_bundle(canonical_json(broken), enc.blobs))
    assert report.kind == "format" and "record bundle: missing or malformed" in report.why
    # The reader raises the class the kind names: a missing version is NotFoundError.
    with pytest.raises(NotFoundError, match="library service refused .*manifests/77: library version 77 does not"):
        remote.sync(77)
    # Still serving, nothing was written.
    assert remote.head().number == 1
    data, fields = decode_blob(
        list(reader_session.get(f"{base}/records/mug?version=1", timeout=10))[0].ok.payload.to_bytes()
    )
    assert fields["name"] == "mug" and fields["version"] == 1
    deadline = time.time() + 5
    while len(errors) < len(bad) + 5 and time.time() < deadline:
        time.sleep(0.05)
    assert len(errors) >= len(bad) + 5 and all(e.process == "library" for e in errors)
    sub.undeclare()


def _refusal(session, selector, payload=None) -> ErrorReport:
    """The service's error reply to a query (exactly one reply, an error)."""
    replies = list(session.get(selector, payload=payload, timeout=10))
    assert len(replies) == 1 and replies[0].err is not None, selector
    return ErrorReport.from_bytes(replies[0].err.payload.to_bytes())


BAD_VERSION_SELECTORS = [
    "manifests/ 1",
    "manifests/+1",
    "manifests/0001",
    "manifests/1_0",
    "manifests/\u0661",
    "manifests/-1",
    "manifests/99999999999999999999999",
    "manifests/1e3",
    "records/mug?version=+1",
    "records/mug?version=01",
    "records/mug?version=\u0661",
    "records/mug?version=99999999999999999999999",
    "log?since=+1",
    "log?since=",
    "log?since=99999999999999999999999",
]


def test_version_numbers_in_selectors_are_strict_ascii_digits(served, reader_session):
    """``int()`` reads " 1", "+1", "0001", "1_0" and Arabic-Indic digits; a selector must say "1"."""
    base = f"demograsp/{NS}/library"
    for selector in BAD_VERSION_SELECTORS:
        report = _refusal(reader_session, f"{base}/{selector}")
        assert report.kind == "input" and "expected a version number" in report.why, (selector, report)
    assert _refusal(reader_session, f"{base}/manifests/2").kind == "not_found"  # plain digits: read
    assert (
        decode_blob(list(reader_session.get(f"{base}/manifests/1", timeout=10))[0].ok.payload.to_bytes())[1]["number"]
        == 1
    )


def _envelope(header_text: str, body: bytes = b"") -> bytes:
    raw = header_text.encode()
    return b"DGM1" + struct.pack("<I", len(raw)) + raw + body


def _bundle_header(**array) -> str:
    desc = {"name": "document", "dtype": "uint8", "shape": [4], "offset": 0, "nbytes": 4, **array}
    return json.dumps(
        {"schema": 1, "type": "library_record_bundle", "fields": {"message": "", "index": []}, "arrays": [desc]}
    )


# The crafted headers that used to escape decode() (tests/demograsp/test_codec_fuzz.py has the full set).
CRAFTED_BUNDLES = [
    _envelope(_bundle_header(shape=[2**32, 2**32], nbytes=0), b"abcd"),
    _envelope(_bundle_header(shape=[10**30], nbytes=0), b"abcd"),
    _envelope(_bundle_header().replace('"offset": 0', '"offset": 1e999'), b"abcd"),
    _envelope('{"schema": 1, "type": "library_record_bundle", "fields": {"n": 1' + "0" * 5000 + "}}"),
    _envelope(_bundle_header(offset=0.0), b"abcd"),
    _envelope(_bundle_header(shape=[True, 4]), b"abcd"),
    _envelope(_bundle_header().replace('"schema": 1', '"schema": true'), b"abcd"),
    _envelope(_bundle_header(shape=[1] * 1000, nbytes=1), b"abcd"),
]


def test_crafted_and_mutated_payloads_never_take_the_service_down(served, reader_session, tmp_path, make_record):
    """The payloads that killed `sim serve` (and a few hundred seeded mutations) sent to a running service."""
    remote = _remote(reader_session, tmp_path)
    add = f"demograsp/{NS}/library/add"
    for payload in CRAFTED_BUNDLES:
        report = _refusal(reader_session, add, payload)
        assert report.kind == "format", report
    enc = encode_record(make_record("crafted", 5))
    good = encode_bundle(enc.document_bytes, enc.blobs)
    rng = np.random.default_rng(7)
    for _ in range(300):
        data = bytearray(good)
        if rng.random() < 0.5:
            del data[int(rng.integers(8, len(data))) :]  # truncated
        else:
            for i in rng.integers(0, min(len(data), 4096), int(rng.integers(1, 6))):  # mostly in the header
                data[i] ^= int(rng.integers(1, 256))
        replies = list(reader_session.get(add, payload=bytes(data), timeout=10))
        assert len(replies) == 1, "the service stopped answering"
        if replies[0].err is not None:  # a mutation may leave a valid bundle: then it is simply added
            report = ErrorReport.from_bytes(replies[0].err.payload.to_bytes())
            assert report.kind != "internal", report
    # Still serving, and a well-formed request gets a good answer.
    info = remote.add(make_record("after", 6))
    assert info.number == remote.head().number and remote.sync().number == info.number
    assert "after" in remote.view().names() and remote.record("mug").name == "mug"


def test_reader_picks_the_error_class_from_the_kind_not_the_text(tmp_path, free_port):
    """A peer whose text says one thing and whose kind another: the kind decides, the text is shown."""
    keys = LibraryKeys(NS)
    answers = {
        "head": ErrorReport("library", "head", "InputError: looks like input", kind="not_found"),
        "log": ErrorReport("library", "log", "disk on fire", kind="internal"),
        "manifests/head": ErrorReport("library", "m", "NotFoundError: x", kind="format"),
    }

    def fake(query):
        with query:
            query.reply_err(answers[str(query.key_expr).removeprefix(keys.base + "/")].to_bytes())

    with (
        zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"])) as server,
        zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
    ):
        queryables = [server.declare_queryable(k, fake) for k in (keys.head, keys.log, keys.manifests)]
        remote = RemoteLibrary(client, tmp_path / "cache", NS, timeout_s=5)
        deadline = time.time() + 10
        while True:  # until the routes to the fake peer exist
            try:
                remote.head()
            except NotFoundError as exc:
                if "looks like input" in str(exc):
                    break
                assert time.time() < deadline, exc
                time.sleep(0.2)
        with pytest.raises(ServiceError, match=r"failed to answer .*log.* \(internal\): disk on fire"):
            remote.log()
        with pytest.raises(FormatError, match="NotFoundError: x"):
            remote.sync()
        for q in queryables:
            q.undeclare()


def test_in_process_service_with_two_sessions(tmp_path, free_port, make_record):
    with Library(tmp_path / "lib", threadsafe=True) as lib:
        lib.add(make_record("mug", 1))
        with (
            zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"])) as server,
            zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
        ):
            service = LibraryService(lib, server, NS)
            stop = threading.Event()
            runner = threading.Thread(target=service.run, args=(stop,))
            runner.start()
            try:
                remote = _remote(client, tmp_path)
                remote.follow()
                lib.remove("mug")
                assert remote.wait_for(2, timeout_s=10) and remote.view().names() == []
                with pytest.raises(NotFoundError, match="no object named 'mug'"):
                    remote.record("mug")
                remote.close()
                # A restarted reader reopens the version its cache holds, before any query.
                again = RemoteLibrary(client, tmp_path / "cache", NS)
                assert again.number == 2 and again.view().hash == lib.head().hash
                assert not again.sync().switched
            finally:
                stop.set()
                runner.join()
                service.close()
    with pytest.raises(FormatError):
        decode_blob(b"DGM1" + b"\xff\xff\xff\xff")


def test_follower_catches_up_with_a_version_committed_while_the_service_was_down(tmp_path, free_port, make_record):
    """No event announces a version committed while no service ran: the follower must re-sync anyway."""
    root = tmp_path / "served"
    with Library(root) as lib:
        lib.add(make_record("mug", 1))
    proc = _start_service(root, free_port)
    with zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as session:
        remote = _remote(session, tmp_path)
        remote.follow()
        try:
            _stop_service(proc)
            with Library(root) as lib:  # a local writer while the service is down
                v2 = lib.add(make_record("drill", 2))
            proc = _start_service(root, free_port)
            assert remote.wait_for(2, timeout_s=20), remote.last_error
            assert remote.view().hash == v2.hash and remote.view().names() == ["drill", "mug"]
        finally:
            remote.close()
            _stop_service(proc)


def test_service_announces_its_head_to_a_follower_that_appears(tmp_path, free_port, make_record):
    """A subscriber to events that appears after the service started hears the head without any commit."""
    from library.messages import EVENT_TYPE, decode_version

    with Library(tmp_path / "lib", threadsafe=True) as lib:
        head = lib.add(make_record("mug", 1))
        with (
            zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"])) as server,
            zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
        ):
            service = LibraryService(lib, server, NS)
            stop = threading.Event()
            runner = threading.Thread(target=service.run, args=(stop,))
            runner.start()
            heard = threading.Event()
            events = []

            def on_event(sample):
                events.append(decode_version(sample.payload.to_bytes(), EVENT_TYPE))
                heard.set()

            try:
                sub = client.declare_subscriber(LibraryKeys(NS).events, on_event)
                assert heard.wait(10), "no event announced the head to the new follower"
                assert events[0].number == 1 and events[0].hash == head.hash
                sub.undeclare()
            finally:
                stop.set()
                runner.join()
                service.close()


def test_follower_checks_the_head_when_no_event_comes(tmp_path, free_port, make_record):
    """A service that publishes no events at all (its run loop is not started): following still catches up."""
    with Library(tmp_path / "lib", threadsafe=True) as lib:
        lib.add(make_record("mug", 1))
        with (
            zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"])) as server,
            zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
        ):
            service = LibraryService(lib, server, NS)  # queryables only: no run(), so no events
            remote = RemoteLibrary(client, tmp_path / "cache", NS, timeout_s=5, resync_s=0.5)
            try:
                remote.follow()
                lib.add(make_record("drill", 2))
                assert remote.wait_for(2, timeout_s=20), remote.last_error
                assert remote.view().names() == ["drill", "mug"]
            finally:
                remote.close()
                service.close()


@pytest.mark.slow
def test_a_100_mib_add_payload_is_dropped_by_a_limited_session(tmp_path, free_port, make_record):
    """At the real bound (64 MiB + framing): zenoh drops the payload as it arrives; the service answers on."""
    from demograsp.protocol.limits import apply_payload_limits

    with Library(tmp_path / "lib", threadsafe=True) as lib:
        lib.add(make_record("mug", 1))
        server_conf = apply_payload_limits(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"]))
        with (
            zenoh.open(server_conf) as server,
            zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
        ):
            service = LibraryService(lib, server, NS)
            try:
                remote = _remote(client, tmp_path)
                replies = list(client.get(LibraryKeys(NS).add, payload=bytes(100 * 1024 * 1024), timeout=5))
                assert not any(r.ok for r in replies) and service.errors_reported == 0  # never reached the handler
                assert remote.head().number == 1 and lib.head().number == 1
            finally:
                service.close()


def test_pull_command_mirrors_then_fetches_nothing_new(served, tmp_path):
    """`demograsp library pull` (another process) fetches the blobs once; a second pull reuses the cache."""
    _, port = served
    cache = tmp_path / "pulled"
    argv = [
        sys.executable,
        "-m",
        "demograsp.cli",
        "library",
        "pull",
        "--cache",
        str(cache),
        "--namespace",
        NS,
        "--connect",
        f"tcp/127.0.0.1:{port}",
        "--no-multicast",
        "--json",
    ]
    first = subprocess.run(argv, capture_output=True, text=True, timeout=60, cwd=REPO)
    assert first.returncode == 0, first.stderr
    report = json.loads(first.stdout.splitlines()[-1])
    assert report["version"] == 1 and report["switched"] and report["fetched_blobs"] > 0
    second = subprocess.run(argv, capture_output=True, text=True, timeout=60, cwd=REPO)
    again = json.loads(second.stdout.splitlines()[-1])
    assert again["version"] == 1 and again["fetched_blobs"] == 0


def test_pull_without_a_service_says_so(tmp_path, free_port):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "library",
            "pull",
            "--cache",
            str(tmp_path / "c"),
            "--connect",
            f"tcp/127.0.0.1:{free_port}",
            "--no-multicast",
            "--timeout",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert out.returncode == 2 and "demograsp library serve" in out.stderr and "Traceback" not in out.stderr


def test_sync_of_one_new_version_fetches_its_shard_root_and_record_only(served, reader_session, tmp_path, make_record):
    root, _ = served
    with Library(root) as lib:
        for i in range(40):  # enough objects that most shards are filled
            lib.add(make_record(f"obj_{i:02d}", 100 + i))
    remote = _remote(reader_session, tmp_path)
    assert remote.number == 41
    cached = set(remote.cache.hashes())
    with Library(root) as lib:
        v = lib.add(make_record("newcomer", 7))
        shards = ManifestRoot.from_bytes(lib.blobs.get(v.hash)).shards
        old_shards = ManifestRoot.from_bytes(lib.blobs.get(lib.version(41).hash)).shards
        doc = lib.checkout().document("newcomer")
        rid = lib.checkout().record_id("newcomer")
    changed = {h for h, old in zip(shards, old_shards) if h != old}
    assert changed == {shards[shard_of("newcomer")]}
    report = remote.sync()
    assert report.switched and report.number == v.number and remote.view().hash == v.hash
    expected = ({v.hash} | changed | {rid} | set(record_blob_hashes(doc))) - cached
    assert set(report.fetched) == expected and len(report.fetched) == len(expected)
    assert len(remote.view()) == 42 and remote.record("newcomer").name == "newcomer"


def test_follower_survives_a_malformed_manifest_reply_and_keeps_following(tmp_path, free_port, make_record):
    """A peer answering manifests/head with a reply whose free fields are garbage (number "x").

    The reader takes the version number from the hash-checked manifest, keeps its follow
    thread alive, and switches to a real service's version once one answers.
    """
    from library.manifest import Manifest
    from library.messages import encode_blob

    keys = LibraryKeys(NS)
    fake = Manifest(0, None, 0.0, {"op": "create", "names": []}).to_bytes()
    fake_hash = hashlib.sha256(fake).hexdigest()

    def hostile(query):
        with query:
            query.reply(str(query.key_expr), encode_blob(fake_hash, fake, number="x"))

    with (
        Library(tmp_path / "lib", threadsafe=True) as lib,
        zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{free_port}"])) as server,
        zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{free_port}"])) as client,
    ):
        queryable = server.declare_queryable(keys.manifests, hostile)
        remote = RemoteLibrary(client, tmp_path / "cache", NS, timeout_s=2)
        deadline = time.time() + 10
        remote.follow()
        while remote.number == -1 and remote._worker.is_alive():
            assert time.time() < deadline, f"the hostile reply never reached the follower ({remote.last_error!r})"
            remote.follow()  # wakes the follow thread: one sync against the hostile peer
            time.sleep(0.2)
        assert remote._worker.is_alive(), "the follow thread died on a malformed reply"
        # The manifest itself is whole and hash-consistent: the number is taken from it, not the field.
        assert remote.number == 0 and remote.view().hash == fake_hash
        with pytest.raises(FormatError, match="manifest of version 0"):
            remote.sync(5)  # asked for version 5, answered with another version's manifest
        queryable.undeclare()
        service = LibraryService(lib, server, NS)
        stop = threading.Event()
        runner = threading.Thread(target=service.run, args=(stop,))
        runner.start()
        try:
            lib.add(make_record("mug", 1))
            assert remote.wait_for(1, timeout_s=10) and remote.view().names() == ["mug"]
        finally:
            remote.close()
            stop.set()
            runner.join()
            service.close()
