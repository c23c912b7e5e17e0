"""``sim evaluate --teach``: record a demonstration of every object and teach it, as a user would.

Both steps run as the real commands in subprocesses (``demograsp sim record-demo`` and
``demograsp teach``): the teacher sees only the demonstration folder, never the simulator.
Demonstrations use their own seeds (``demo_seed + k``), separate from the trial seeds.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from demograsp.errors import InputError

__all__ = ["teach_objects", "run_step"]


def run_step(cmd: list[str], what: str) -> str:
    """Run one CLI step as a subprocess; its stdout, or InputError naming ``what`` and the step's last error line."""
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise InputError(f"{what} failed: {last}")
    return out.stdout


def teach_objects(
    names,
    object_dirs,
    library: Path,
    grasp: str = "side",
    fraction: float = 1.0,
    frames: int = 300,
    demo_seed: int = 1000,
    completion: bool = True,
    work: Path = Path("out/evaluate"),
    show: bool = True,
    config: Path | None = None,
    debug_dir: Path | None = None,
    announce=None,
    keep_going: bool = False,
) -> dict:
    """Record and teach every object into ``library`` (a fresh one: an existing folder is refused).

    ``config``: a config overrides file the teacher is run with (``--config``).
    ``debug_dir``: the teacher writes its debug page for each object to ``debug_dir/<name>``.
    ``announce(name, step)``: told before each step ("record" or "teach") starts.
    ``keep_going``: an object whose teaching fails gets ``{"error": ...}`` and the next one is
    taught (otherwise the InputError ends it all).

    Returns what was taught: per object the demonstration folder, seed and the teacher's summary.
    """
    from demograsp.progress import progress_bar

    library = Path(library)
    if library.exists() and any(library.iterdir()):
        raise InputError(
            f"--teach makes a fresh library, but {library} is not empty; remove it or give another --library"
        )
    base = [sys.executable, "-m", "demograsp.cli"]
    dirs = [a for d in object_dirs for a in ("--object-dir", str(d))]
    taught = {}
    with progress_bar(2 * len(names), "demonstrate and teach", unit="step", enabled=show) as bar:
        for k, name in enumerate(names):
            seed = demo_seed + k
            demo = Path(work) / "demos" / f"{name}_{grasp}_f{frames}_x{fraction}_s{seed}"
            t0 = time.perf_counter()
            bar.set_description(f"recording {name}")
            if announce is not None:
                announce(name, "record")
            run_step(
                base
                + [
                    "sim",
                    "record-demo",
                    "--object",
                    name,
                    "--grasp",
                    grasp,
                    "--frames",
                    str(frames),
                    "--fraction",
                    str(fraction),
                    "--seed",
                    str(seed),
                    "--out",
                    str(demo),
                    "--overwrite",
                    "--quiet",
                    "--json",
                    *dirs,
                ],
                f"recording the demonstration of {name}",
            )
            bar.update(1)
            t1 = time.perf_counter()
            flags = ([] if completion else ["--no-completion"]) + (["--config", str(config)] if config else [])
            flags += ["--debug-dir", str(Path(debug_dir) / name)] if debug_dir is not None else []
            bar.set_description(f"teaching {name}")
            if announce is not None:
                announce(name, "teach")
            entry = {"demo": str(demo), "demo_seed": seed, "grasp": grasp, "fraction": fraction}
            try:
                entry["teacher"] = json.loads(
                    run_step(
                        base + ["teach", str(demo), "--name", name, "--library", str(library), "--json", *flags],
                        f"teaching {name}",
                    )
                )
            except InputError as exc:
                if not keep_going:
                    raise
                entry["error"] = str(exc)
            bar.update(1)
            entry |= {"record_s": round(t1 - t0, 2), "teach_s": round(time.perf_counter() - t1, 2)}
            taught[name] = entry
    return {"library": str(library), "objects": taught}
