"""``demograsp library ...``: list, show, log, diff, checkout, rollback, remove, verify, export, add, gc, serve.

Every command takes ``--library DIR`` (default: the per-user data folder) and ``--json``.
Imports of the store happen inside the handlers so ``demograsp --help`` stays instant.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from demograsp.cligroup import add_group, add_json_flag
from library.format import default_library_dir

__all__ = ["register", "default_library_dir"]


def _when(t: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t))


def _table(headers: list[str], rows: list[list]) -> str:
    cells = [headers] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _out(args, data, human: str) -> int:
    print(json.dumps(data, indent=2, sort_keys=True) if args.json else human)
    return 0


def _open(args, create: bool = False):
    from library.store import Library

    return Library(args.library, create=create)


def _version_line(v) -> str:
    names = ", ".join(v.change.get("names", []))
    return f"version {v.number} {v.hash[:12]} {v.op} {names}".rstrip()


# Handlers ---------------------------------------------------------------------------


def _list(args) -> int:
    with _open(args) as lib:
        info = lib.version(args.version)
        rows = lib.list(info.number)
    data = {"version": info.number, "hash": info.hash, "records": [r.to_json() for r in rows]}
    table = _table(
        ["name", "record", "grasps", "points", "faces", "bytes", "created"],
        [
            [r.name, r.record_id[:12], r.n_grasps, r.n_points, r.n_faces, r.total_bytes, _when(r.created_unix)]
            for r in rows
        ],
    )
    return _out(args, data, f"library version {info.number} ({info.hash[:12]}): {len(rows)} objects\n{table}")


def _show(args) -> int:
    with _open(args) as lib:
        view = lib.checkout(args.version)
        doc = view.document(args.name)
        rid = view.record_id(args.name)
    geo = doc["geometry"]
    lines = [
        f"{doc['name']}  record {rid}  (library version {view.number})",
        f"  created {_when(doc['created_unix'])}, software {doc['software_version']}, demo {doc['demo_digest'][:16]}",
        f"  mesh: {geo['mesh']['vertices']} vertices, {geo['mesh']['faces']} faces; "
        f"cloud: {geo['cloud']['points']} points; descriptor: {geo['descriptor']['dim']} dims",
        f"  features: {', '.join(geo['features']['arrays']) or 'none'}; symmetry: {geo['symmetry']}",
        f"  quality: {json.dumps(doc['quality'])}",
    ]
    for i, g in enumerate(doc["grasps"]):
        t = g["T_object_palm"]
        lines.append(
            f"  grasp {i}: {g['kind']}, opening {g['opening_m']:.3f} m, palm at "
            f"({t[3]:.3f}, {t[7]:.3f}, {t[11]:.3f}) m, hand fit {g['hand']['fit_residual_m'] * 1000:.1f} mm"
        )
    return _out(args, {"version": view.number, "record_id": rid, "record": doc}, "\n".join(lines))


def _log(args) -> int:
    with _open(args) as lib:
        versions = lib.log()
    table = _table(
        ["version", "hash", "op", "names", "records", "created"],
        [
            [v.number, v.hash[:12], v.op, ",".join(v.change.get("names", [])), v.n_records, _when(v.created_unix)]
            for v in reversed(versions)
        ],
    )
    return _out(args, {"versions": [v.to_json() for v in versions]}, table)


def _diff(args) -> int:
    with _open(args) as lib:
        d = lib.diff(args.v1, args.v2)
    lines = [f"version {d['from']} -> {d['to']}"]
    lines += [f"+ {a['name']} ({a['record_id'][:12]})" for a in d["added"]]
    lines += [f"- {r['name']} ({r['record_id'][:12]})" for r in d["removed"]]
    lines += [
        f"~ {c['name']} ({c['from_record'][:12]} -> {c['to_record'][:12]}, grasps {c['grasps_from']} -> "
        f"{c['grasps_to']})"
        for c in d["changed"]
    ]
    lines.append(f"  {d['unchanged']} unchanged")
    return _out(args, d, "\n".join(lines))


def _checkout(args) -> int:
    from library.record_codec import write_record_dir

    with _open(args) as lib:
        view = lib.checkout(args.version)
        written = []
        if args.out is not None:
            for record in view.records():
                written.append(str(write_record_dir(record, args.out / record.name)))
        data = {"version": view.number, "hash": view.hash, "records": view.manifest.records, "written": written}
    human = f"version {view.number} ({view.hash}) holds {len(view)} objects: {', '.join(view.names()) or 'none'}"
    if written:
        human += f"\nwrote {len(written)} record folders under {args.out}"
    return _out(args, data, human)


def _commit_result(args, info, before: int) -> int:
    made = info.number > before
    human = _version_line(info) if made else f"nothing changed; head stays version {info.number}"
    return _out(args, {"created": made, "version": info.to_json()}, human)


def _add(args) -> int:
    from library.record_codec import read_record_dir

    record = read_record_dir(args.record_dir)  # refuses malformed records before opening the library
    with _open(args, create=True) as lib:
        before = lib.head().number
        return _commit_result(args, lib.add(record, message=args.message), before)


def _remove(args) -> int:
    with _open(args) as lib:
        before = lib.head().number
        return _commit_result(args, lib.remove(args.name, message=args.message), before)


def _rollback(args) -> int:
    with _open(args) as lib:
        before = lib.head().number
        return _commit_result(args, lib.rollback(args.version, message=args.message), before)


def _verify(args) -> int:
    from demograsp.progress import progress_bar

    with _open(args) as lib:
        total = sum(1 for _ in lib.blobs.hashes()) + len(lib.catalog.all_record_ids()) + lib.head().number + 1
        with progress_bar(total, "verify", enabled=not args.json and sys.stderr.isatty()) as bar:
            report = lib.verify(bar)
    human = (
        f"checked {report.blobs_checked} blobs ({report.bytes_checked} bytes), {report.records_checked} "
        f"records, {report.versions_checked} versions: " + ("OK" if report.ok else "DAMAGED")
    )
    human += "".join(f"\n  {p}" for p in report.problems)
    _out(args, report.to_json(), human)
    return 0 if report.ok else 1


def _export(args) -> int:
    from library.export import export_record

    with _open(args) as lib:
        record = lib.get(args.name, args.version)
    out = args.out or Path(f"{args.name}.{args.format}")
    export_record(record, args.format, out)
    return _out(args, {"path": str(out), "format": args.format}, f"wrote {out}")


def _gc(args) -> int:
    with _open(args) as lib:
        count, freed = lib.gc(args.grace_s)
    return _out(args, {"deleted_blobs": count, "freed_bytes": freed}, f"deleted {count} unused blobs ({freed} bytes)")


def _serve(args) -> int:
    from library.service import run_from_args

    return run_from_args(args)


# Registration -----------------------------------------------------------------------


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--library",
        type=Path,
        default=default_library_dir(),
        metavar="DIR",
        help="library folder (default: %(default)s)",
    )
    add_json_flag(p)


def _version_number(text: str) -> int:
    """Argparse type of version arguments: strict digits (library.format.parse_version)."""
    from demograsp.errors import InputError
    from library.format import parse_version

    try:
        return parse_version(text)
    except InputError as exc:  # argparse prints it as a usage error, exit status 2
        raise argparse.ArgumentTypeError(str(exc)) from None


def _version_arg(p, name="--version", help="library version (default: head)"):
    p.add_argument(name, type=_version_number, default=None, help=help)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demograsp library ...`` to the top-level subparsers."""
    _, cmds = add_group(sub, "library", help="the versioned object library (list, add, verify, serve ...)")

    def cmd(name, func, help):
        p = cmds.add_parser(name, help=help, description=help)
        _common(p)
        p.set_defaults(func=func)
        return p

    _version_arg(cmd("list", _list, "list the objects of a version"))
    p = cmd("show", _show, "show one object's record")
    p.add_argument("name")
    _version_arg(p)
    cmd("log", _log, "list every version, newest first")
    p = cmd("diff", _diff, "what changed between two versions")
    p.add_argument("v1", type=_version_number)
    p.add_argument("v2", type=_version_number)
    p = cmd("checkout", _checkout, "read exactly what a version held (optionally write its record folders)")
    p.add_argument("version", type=_version_number)
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="write each record to DIR/<name>/")
    p = cmd("rollback", _rollback, "make a new version holding what an older version held")
    p.add_argument("version", type=_version_number)
    p.add_argument("-m", "--message", default="")
    p = cmd("remove", _remove, "make a new version without an object")
    p.add_argument("name")
    p.add_argument("-m", "--message", default="")
    p = cmd("add", _add, "add a record folder (record.json + files, docs/library-format.md)")
    p.add_argument("record_dir", type=Path, metavar="RECORD_DIR")
    p.add_argument("-m", "--message", default="")
    cmd("verify", _verify, "recompute every hash; exit 1 naming what is damaged")
    p = cmd("export", _export, "write an object's mesh (ply) or mesh + hands (glb)")
    p.add_argument("name")
    p.add_argument("--format", choices=("glb", "ply"), required=True)
    p.add_argument("--out", type=Path, default=None, help="output file (default: NAME.FORMAT)")
    _version_arg(p)
    p = cmd("gc", _gc, "delete blobs no version uses (left by interrupted writers)")
    p.add_argument("--grace-s", type=float, default=3600.0, help="spare blobs younger than this (default: 1 h)")
    p = cmd("serve", _serve, "serve the library over zenoh (queryables under library/**, events)")
    from demograsp.transport import add_transport_args

    add_transport_args(p)
    from library.pull_cli import add_pull_command

    add_pull_command(cmds)
