"""Key tokens (namespaces, camera ids, process names) are validated whole."""

from __future__ import annotations

import pytest

from demograsp import keys
from demograsp.errors import InputError


@pytest.mark.parametrize("token", ["default\n", "head\n", "", "a" * 65, "a/b", "a*", "x$y"])
def test_bad_key_tokens_are_refused(token):
    with pytest.raises(InputError, match="zenoh key token"):
        keys.validate_namespace(token)


def test_a_trailing_newline_does_not_make_a_second_namespace():
    with pytest.raises(InputError, match="zenoh key token"):
        keys.prefix("default\n")
    with pytest.raises(InputError, match="zenoh key token"):
        keys.camera_rgbd("head\n")
    assert keys.prefix("lab-2_b") == "demograsp/lab-2_b"
