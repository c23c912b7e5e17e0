"""Fuzzing the envelope codec: whatever the bytes, ``decode`` returns or raises FormatError.

A service decodes messages from any peer on the network; any other exception (ValueError,
OverflowError, TypeError, MemoryError ...) would escape its handlers' input-error path.
Seeded: 7,000 messages, well under a second.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from demograsp.errors import FormatError
from demograsp.protocol import ErrorReport, decode, encode

SEED = 20240611
N_BYTE_MUTATIONS = 3000
N_HEADER_MUTATIONS = 3000
N_RANDOM_HEADERS = 1000

# Values that have broken decoders: wrong types where ints are wanted, bounds, huge numbers.
NASTY_TEXT = [
    "true",
    "false",
    "null",
    "0",
    "-1",
    "1.0",
    "1e999",
    "-1e999",
    "NaN",
    "Infinity",
    "2.5",
    str(2**31),
    str(2**32),
    str(2**63 - 1),
    str(2**63),
    str(-(2**63) - 1),
    str(10**30),
    "1" + "0" * 5000,
    '""',
    '"4"',
    '"uint8"',
    "[]",
    "[1]",
    "[-1]",
    "[0]",
    "[4294967296,4294967296]",
    "[1e999]",
    "[true]",
    '["4"]',
    "[" * 50 + "]" * 50,
    "{}",
    '{"name":"a"}',
    "[[[[]]]]",
]


def _header_of(header: dict, body: bytes = b"") -> bytes:
    raw = json.dumps(header).encode()
    return b"DGM1" + struct.pack("<I", len(raw)) + raw + body


def _array_header(**desc) -> bytes:
    d = {"name": "a", "dtype": "uint8", "shape": [4], "offset": 0, "nbytes": 4, **desc}
    return _header_of({"schema": 1, "type": "t", "fields": {}, "arrays": [d]}, b"abcd")


def _raw_header(text: str, body: bytes = b"") -> bytes:
    raw = text.encode()
    return b"DGM1" + struct.pack("<I", len(raw)) + raw + body


# Headers crafted to get past naive checks: each used to escape decode() as ValueError,
# OverflowError or TypeError (or be accepted), taking down the service that read it.
CRAFTED = {
    "int64 overflow of the size product": (_array_header(shape=[2**32, 2**32], nbytes=0), "out of bounds"),
    "dimension beyond int64": (_array_header(shape=[10**30], nbytes=0), "integer out of range"),
    "zero-sized array of absurd extent": (_array_header(shape=[0, 2**62], nbytes=0), "out of bounds"),
    "too many dimensions": (_array_header(shape=[1] * 1000, nbytes=1), "dimensions"),
    "offset infinity": (
        _raw_header(
            '{"schema":1,"type":"t","fields":{},"arrays":[{"name":"a","dtype":"uint8",'
            '"shape":[4],"offset":1e999,"nbytes":4}]}',
            b"abcd",
        ),
        "must be an integer",
    ),
    "5,000-digit integer": (
        _raw_header('{"schema":1,"type":"t","fields":{"n":1' + "0" * 5000 + "}}"),
        "integer out of range",
    ),
    "float offset": (_array_header(offset=0.0), "must be an integer"),
    "bool nbytes": (_array_header(shape=[1], nbytes=True), "must be an integer"),
    "bool in shape": (_array_header(shape=[True, 4]), "must be an integer"),
    "float in shape": (_array_header(shape=[4.0]), "must be an integer"),
    "string shape": (_array_header(shape="4"), "shape must be a list"),
    "string nbytes": (_array_header(nbytes="4"), "must be an integer"),
    "numeric name": (_array_header(name=4), "name must be a string"),
    "descriptor not an object": (
        _header_of({"schema": 1, "type": "t", "fields": {}, "arrays": [7]}),
        "array descriptor",
    ),
    "duplicate array names": (
        _header_of(
            {
                "schema": 1,
                "type": "t",
                "fields": {},
                "arrays": [
                    {"name": "a", "dtype": "uint8", "shape": [2], "offset": 0, "nbytes": 2},
                    {"name": "a", "dtype": "uint8", "shape": [2], "offset": 2, "nbytes": 2},
                ],
            },
            b"abcd",
        ),
        "twice",
    ),
    "schema true": (_header_of({"schema": True, "type": "t", "fields": {}}), "schema version True"),
    "schema 1.0": (_header_of({"schema": 1.0, "type": "t", "fields": {}}), "schema version 1.0"),
    "header not UTF-8": (b"DGM1" + struct.pack("<I", 2) + b"\xff\xfe", "not valid JSON"),
}


def _seeds() -> list[bytes]:
    """Well-formed messages to mutate: several types, dtypes, shapes, empty arrays."""
    rng = np.random.default_rng(0)
    return [
        encode(
            "scene_frame",
            {"frame_id": 1, "camera_id": "head", "fx": 500.0},
            {
                "rgb": rng.integers(0, 255, (4, 5, 3), dtype=np.uint8),
                "depth": rng.uniform(0, 2, (4, 5)).astype(np.float32),
            },
        ),
        encode(
            "grasp_command", {"target": "mug", "opening_m": [0.05, 0.06]}, {"T_base_palm": np.stack([np.eye(4)] * 2)}
        ),
        encode(
            "t", {"nested": {"a": [1, 2, {"b": None}]}}, {"e": np.zeros((0, 3), np.int64), "b": np.array([True, False])}
        ),
        ErrorReport("sim", "x", "y").to_bytes(),
    ]


def _split(message: bytes) -> tuple[dict, bytes]:
    (hlen,) = struct.unpack("<I", message[4:8])
    return json.loads(message[8 : 8 + hlen]), message[8 + hlen :]


def _paths(value, prefix=()):
    """Every path (tuple of keys / indices) into a JSON value, the root included."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


def _replace_with_marker(header: dict, path: tuple):
    """A copy of ``header`` with the value at ``path`` replaced by a marker string."""
    if not path:
        return "@@MARK@@"
    copy = json.loads(json.dumps(header))
    node = copy
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = "@@MARK@@"
    return copy


def _mutate_bytes(rng: np.random.Generator, message: bytes) -> bytes:
    data = bytearray(message)
    op = rng.integers(0, 5)
    if op == 0:  # flip bytes
        for i in rng.integers(0, len(data), rng.integers(1, 8)):
            data[i] ^= int(rng.integers(1, 256))
    elif op == 1:  # truncate
        del data[int(rng.integers(0, len(data))) :]
    elif op == 2:  # insert random bytes
        i = int(rng.integers(0, len(data) + 1))
        data[i:i] = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
    elif op == 3:  # overwrite the header length
        data[4:8] = struct.pack("<I", int(rng.integers(0, 2**32)))
    else:  # duplicate a chunk
        i, j = sorted(rng.integers(0, len(data), 2))
        data[j:j] = data[i:j]
    return bytes(data)


def _mutate_header(rng: np.random.Generator, message: bytes) -> bytes:
    """Replace one value anywhere in the header by a nasty one, keeping the envelope consistent."""
    header, body = _split(message)
    paths = list(_paths(header))
    path = paths[int(rng.integers(0, len(paths)))]
    text = json.dumps(_replace_with_marker(header, path))
    nasty = NASTY_TEXT[int(rng.integers(0, len(NASTY_TEXT)))]
    return _raw_header(text.replace('"@@MARK@@"', nasty), body)


def _random_header(rng: np.random.Generator) -> bytes:
    """A header assembled from the schema's keys with random (often wrong) values."""
    pick = lambda: NASTY_TEXT[int(rng.integers(0, len(NASTY_TEXT)))]  # noqa: E731
    desc = ",".join(
        f'"{k}":{pick() if rng.random() < 0.5 else good}'
        for k, good in [("name", '"a"'), ("dtype", '"uint8"'), ("shape", "[4]"), ("offset", "0"), ("nbytes", "4")]
    )
    schema = "1" if rng.random() < 0.7 else pick()
    arrays = f"[{{{desc}}}]" if rng.random() < 0.8 else pick()
    return _raw_header(f'{{"schema":{schema},"type":"t","fields":{{}},"arrays":{arrays}}}', b"abcd")


def _decode_only_format_errors(data: bytes) -> None:
    try:
        _, fields, arrays = decode(data)
    except FormatError:
        return
    assert isinstance(fields, dict)
    for arr in arrays.values():
        assert isinstance(arr, np.ndarray) and arr.nbytes <= len(data)


@pytest.mark.parametrize("name", list(CRAFTED))
def test_crafted_headers_are_format_errors(name):
    data, match = CRAFTED[name]
    with pytest.raises(FormatError, match=match):
        decode(data)


def test_random_and_mutated_messages_only_ever_raise_format_error():
    rng = np.random.default_rng(SEED)
    seeds = _seeds()
    for _ in range(N_BYTE_MUTATIONS):
        _decode_only_format_errors(_mutate_bytes(rng, seeds[int(rng.integers(0, len(seeds)))]))
    for _ in range(N_HEADER_MUTATIONS):
        _decode_only_format_errors(_mutate_header(rng, seeds[int(rng.integers(0, len(seeds)))]))
    for _ in range(N_RANDOM_HEADERS):
        _decode_only_format_errors(_random_header(rng))


def test_error_report_decoder_only_raises_format_error():
    rng = np.random.default_rng(SEED + 1)
    seed = ErrorReport("library", "what", "why", kind="not_found").to_bytes()
    for _ in range(1000):
        data = _mutate_header(rng, seed) if rng.random() < 0.5 else _mutate_bytes(rng, seed)
        try:
            report = ErrorReport.from_bytes(data)
        except FormatError:
            continue
        assert isinstance(report.why, str) and report.kind in ErrorReport.KINDS
