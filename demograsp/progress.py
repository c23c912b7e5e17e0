"""Progress reporting for long work, with a do-nothing variant (no ``if enabled:``)."""

from __future__ import annotations

from typing import Protocol

__all__ = ["Progress", "NullProgress", "progress_bar"]


class Progress(Protocol):
    def update(self, n: int = 1) -> None: ...
    def set_description(self, text: str) -> None: ...
    def close(self) -> None: ...


class NullProgress:
    """Accepts progress updates and shows nothing (scripts, tests, ``--json``)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_description(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def progress_bar(total: int | None, desc: str, unit: str = "item", enabled: bool = True, leave: bool = False):
    """A tqdm bar on stderr, or a :class:`NullProgress` when disabled."""
    if not enabled:
        return NullProgress()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=leave)
