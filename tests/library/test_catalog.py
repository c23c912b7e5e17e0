"""The SQLite catalog under concurrent creation: every racing process opens it."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import pytest

from library.catalog import Catalog


def _open(path: str, barrier, results) -> None:
    barrier.wait()  # all processes switch the new file to WAL at the same moment
    try:
        catalog = Catalog(Path(path))
        catalog.initialise()
        catalog.close()
        results.put("ok")
    except Exception as exc:  # reported to the test, which names it
        results.put(repr(exc))


def test_processes_racing_to_create_a_catalog_all_open_it(tmp_path):
    # Without a retry, SQLite answers the WAL switch "database is locked" at once in a few
    # percent of such races (seen here: 12 of 450 opens), failing a writer.
    ctx = mp.get_context("spawn")
    failures = []
    for round_ in range(25):
        path = tmp_path / f"c{round_}" / "catalog.sqlite"
        path.parent.mkdir()
        barrier, results = ctx.Barrier(3), ctx.Queue()
        procs = [ctx.Process(target=_open, args=(str(path), barrier, results)) for _ in range(3)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(timeout=60)
        failures += [r for r in (results.get(timeout=10) for _ in procs) if r != "ok"]
    assert not failures


def test_a_writer_waiting_too_long_for_the_lock_gets_a_busy_error(tmp_path):
    """Busy is its own error kind: a service replies "busy" (retry), not "internal error"."""
    from demograsp.protocol.messages import kind_of
    from library.catalog import CatalogBusyError

    holder, waiter = Catalog(tmp_path / "c.sqlite"), Catalog(tmp_path / "c.sqlite", busy_timeout_s=0.05)
    holder.initialise()
    with holder.write():
        with pytest.raises(CatalogBusyError, match="held by another writer") as caught:
            with waiter.write():
                pass
    assert kind_of(caught.value) == "busy"
    with waiter.write():  # free again
        pass
    holder.close()
    waiter.close()
