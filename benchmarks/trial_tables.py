"""The paper's trial tables from `demograsp sim evaluate` reports: success % / planning attempts per object.

Usage:
    python benchmarks/trial_tables.py --title "Table I" \\
        "DemoGrasp=out/single/report.json" "no completion=out/nc/report.json" \\
        "baseline=out/baseline/report.json" "oracle=out/oracle/report.json" [--json out/table1.json]
    python benchmarks/trial_tables.py --title "Partial demonstrations" \\
        "1.0=out/f1.0/report.json" "0.5=out/f0.5/report.json" "0.3=out/f0.3/report.json"

Each ``LABEL=REPORT`` is one row (a method, a library, a demonstration fraction: whatever
the reports differ by; a report does not know what its library was taught from, so the
label says it). Columns are the objects of the first report, in its order, then the mean
over all trials. Prints a Markdown table (``success % / attempts``, as the paper's Table I)
and, with ``--json``, writes the rows with their trial counts.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _row(label: str, path: Path) -> dict:
    try:
        report = json.loads(path.read_text())
        summary = report["summary"]
        cells = {
            r["object"]: {
                "successes": int(r["successes"]),
                "trials": int(r["trials"]),
                "mean_planning_attempts": float(r["mean_planning_attempts"]),
            }
            for r in summary
            if r["object"] != "mean"  # the report's own mean row: recomputed below over all trials
        }
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SystemExit(f"{path}: not a `demograsp sim evaluate` report ({err}); pass LABEL=REPORT.json") from None
    trials = sum(c["trials"] for c in cells.values())
    return {
        "label": label,
        "report": str(path),
        "method": report.get("method"),
        "others_per_scene": report.get("others_per_scene"),
        "objects": cells,
        "mean": {
            "successes": sum(c["successes"] for c in cells.values()),
            "trials": trials,
            "mean_planning_attempts": sum(c["mean_planning_attempts"] * c["trials"] for c in cells.values())
            / max(trials, 1),
        },
    }


def _cell(c: dict | None) -> str:
    if c is None:
        return "-"
    return f"{100.0 * c['successes'] / max(c['trials'], 1):.1f} / {c['mean_planning_attempts']:.2f}"


def markdown(title: str, rows: list[dict]) -> str:
    objects = list(rows[0]["objects"])
    lines = [
        f"**{title}** (success % / planning attempts per trial)",
        "",
        "| | " + " | ".join(objects) + " | mean |",
        "|---|" + "---|" * (len(objects) + 1),
    ]
    for r in rows:
        cells = [_cell(r["objects"].get(o)) for o in objects] + [_cell(r["mean"])]
        lines.append(f"| {r['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rows", nargs="+", metavar="LABEL=REPORT", help="a row's label and its report.json")
    parser.add_argument("--title", default="Grasp trials", help="the table's title")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    rows = []
    for spec in args.rows:
        label, sep, path = spec.partition("=")
        if not sep or not label or not path:
            parser.error(f"{spec!r}: expected LABEL=REPORT.json")
        rows.append(_row(label, Path(path)))
    print(markdown(args.title, rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"title": args.title, "rows": rows}, indent=1))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
