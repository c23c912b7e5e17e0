"""Where the teacher's training commands keep their data, and how they have the simulator make it.

The teacher never imports the sim: ``train-segmenter`` and ``train-completion`` run its
data-making command (``demograsp sim make-training-data`` / ``make-completion-data``) as a
subprocess, into a folder of the cache (``$DEMOGRASP_CACHE`` or the per-user cache) named
after the data's task, seed and counts, and reuse it when it is already there.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["default_data_dir", "make_data", "training_config", "SPLIT_PATH"]

SPLIT_PATH = Path(__file__).resolve().parent / "data" / "split.json"


def default_data_dir(task: str, seed: int, count: int, val_count: int, version: int = 1) -> Path:
    """``<cache>/training_data/<task>-seed<seed>-<count>-<val_count>`` (``-v<version>`` after it from 2).

    ``version`` is the data maker's ``format_version`` the trainer expects, so data made by an
    older maker (other content under the same counts and seed) is never reused.
    """
    import os

    from platformdirs import user_cache_path

    root = Path(os.environ["DEMOGRASP_CACHE"]) if os.environ.get("DEMOGRASP_CACHE") else None
    root = root or user_cache_path("demograsp", appauthor=False)
    suffix = f"-v{version}" if version > 1 else ""
    return root / "training_data" / f"{task}-seed{seed}-{count}-{val_count}{suffix}"


def make_data(sim_command: list[str], out: Path, seed: int, count: int, val_count: int, workers: int, log) -> None:
    """Run ``demograsp sim <sim_command...>`` with the split, counts and seed into ``out``.

    Raises:
        DemoGraspError: the subprocess failed (its own output says why).
    """
    import subprocess
    import sys

    from demograsp.errors import DemoGraspError

    command = [sys.executable, "-m", "demograsp.cli", "sim", *sim_command]
    command += ["--out", str(out), "--count", str(count), "--val-count", str(val_count), "--seed", str(seed)]
    command += ["--split", str(SPLIT_PATH), "--workers", str(workers), "--quiet"]
    log(f"no --data; making it: {' '.join(command[3:])}")
    result = subprocess.run(command)
    if result.returncode != 0:
        raise DemoGraspError(f"making the training data failed (exit status {result.returncode}); see above")


def training_config(cls, updates: dict):
    """``cls``'s defaults with the command line's ``updates`` (flag name -> value).

    Raises:
        InputError: a value out of range, naming its flag.
    """
    from pydantic import ValidationError

    from demograsp.errors import InputError

    try:
        return cls.model_validate({**cls().model_dump(), **updates})
    except ValidationError as exc:
        problem = exc.errors()[0]
        flag = "--" + str(problem["loc"][0]).replace("_", "-") if problem.get("loc") else "a value"
        raise InputError(f"{flag} {problem.get('input')}: {problem['msg'].lower()}") from None
