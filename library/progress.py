"""Progress reporting for long library work, with a do-nothing variant (no ``if enabled:``)."""

from __future__ import annotations

__all__ = ["NullProgress", "progress_bar"]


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


def progress_bar(total: int | None, desc: str, enabled: bool = True):
    """A tqdm bar on stderr, or a :class:`NullProgress` when disabled."""
    if not enabled:
        return NullProgress()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="item", leave=False)
