"""Library wire messages: a malformed message from a peer is a FormatError, never a crash."""

from __future__ import annotations

import hashlib
import time

import numpy as np
import pytest
import zenoh

from demograsp.errors import FormatError, NotFoundError
from demograsp.protocol.codec import encode
from demograsp.transport import make_zenoh_config
from library.keys import LibraryKeys
from library.manifest import VersionInfo
from library.messages import (
    BUNDLE_TYPE,
    LOG_TYPE,
    VERSION_TYPE,
    decode_bundle,
    decode_log,
    decode_version,
    encode_log,
    encode_version,
)
from library.remote import RemoteLibrary


def zenoh_config(listen=(), connect=()):
    return make_zenoh_config(connect=list(connect), listen=list(listen), multicast=False)


H = hashlib.sha256(b"x").hexdigest()
GOOD = VersionInfo(3, H, H, 1.5, "add", {"names": ["mug"]}, 2)


def test_log_and_version_round_trip():
    assert decode_log(encode_log([GOOD, GOOD])) == [GOOD, GOOD]
    assert decode_version(encode_version(GOOD)) == GOOD
    assert decode_version(encode(VERSION_TYPE, {**GOOD.to_json(), "added_later": 1})) == GOOD  # newer peer


@pytest.mark.parametrize(
    "versions",
    [
        "not a list",
        [1],
        [None],
        [{"number": 1}],
        [{**GOOD.to_json(), "number": "3"}],
        [{**GOOD.to_json(), "number": True}],
        [{**GOOD.to_json(), "number": 3.0}],
        [{**GOOD.to_json(), "change": [["names", []]]}],
        [{**GOOD.to_json(), "created_unix": "yesterday"}],
        [{**GOOD.to_json(), "n_records": -1}],
        [{**GOOD.to_json(), "hash": H + "\n"}],
        [{**GOOD.to_json(), "op": 7}],
    ],
)
def test_malformed_log_is_a_format_error(versions):
    with pytest.raises(FormatError, match="library_log"):
        decode_log(encode(LOG_TYPE, {"versions": versions}))


@pytest.mark.parametrize(
    "fields",
    [
        {},
        {**GOOD.to_json(), "number": "3"},
        {**GOOD.to_json(), "number": 2**53},
        {**GOOD.to_json(), "created_unix": float("inf")},
        {**GOOD.to_json(), "parent_hash": 5},
    ],
)
def test_malformed_version_is_a_format_error(fields):
    with pytest.raises(FormatError, match="library_version"):
        decode_version(encode(VERSION_TYPE, fields))


def test_remote_log_from_a_hostile_peer_is_a_format_error(tmp_path, free_port):
    """A peer answering ``log`` with a malformed list: the reader raises FormatError, no traceback."""
    keys = LibraryKeys("msgtest")

    def hostile(query):
        with query:
            query.reply(str(query.key_expr), encode(LOG_TYPE, {"versions": [{"number": 1}]}))

    endpoint = f"tcp/127.0.0.1:{free_port}"
    with zenoh.open(zenoh_config(listen=[endpoint])) as server, zenoh.open(zenoh_config(connect=[endpoint])) as client:
        queryable = server.declare_queryable(keys.log, hostile)
        remote = RemoteLibrary(client, tmp_path / "cache", "msgtest", timeout_s=5)
        with pytest.raises(FormatError, match="library_log"):
            for _ in range(50):  # the route to the queryable may need a moment after connecting
                try:
                    remote.log()
                except NotFoundError:
                    time.sleep(0.2)
        queryable.undeclare()


@pytest.mark.parametrize(
    "index",
    [
        [{"0": "x"}],
        [[H, 0]],
        [[H, "0", 1]],
        [[H, 0.0, 1]],
        [[H, True, 1]],
        [[H, 0, -1]],
        [[H, 0, 2**40]],
        [["nothash", 0, 1]],
        "x",
    ],
)
def test_malformed_bundle_index_is_a_format_error(index):
    data = encode(
        BUNDLE_TYPE,
        {"message": "", "index": index},
        {"document": np.frombuffer(b"{}", np.uint8), "blobs": np.frombuffer(b"x", np.uint8)},
    )
    with pytest.raises(FormatError, match="record bundle"):
        decode_bundle(data)
