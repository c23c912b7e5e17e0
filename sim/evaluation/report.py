"""HTML views of grasp-trial results (a person would rather look than read JSON)."""

from __future__ import annotations

import html
import json
from collections.abc import Sequence

__all__ = ["summary_table_html", "evaluation_html"]

_STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto}img{max-width:100%}"
    "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px}"
    "td.ok{background:#dfd}td.fail{background:#fdd}"
)


def summary_table_html(rows: Sequence[dict]) -> str:
    """The per-object summary rows of :func:`sim.evaluation.harness.summarize` as an HTML table."""
    body = "".join(
        f"<tr><td>{html.escape(r['object'])}</td><td>{r['successes']}/{r['trials']}</td>"
        f"<td>{r['success_rate_pct']:.1f}</td><td>{r['mean_planning_attempts']:.2f}</td>"
        f"<td>{html.escape(', '.join(f'{k} {v}' for k, v in sorted(r['failures'].items())) or '-')}</td></tr>"
        for r in rows
    )
    return (
        "<table><tr><th>object</th><th>success</th><th>rate %</th><th>planning attempts</th>"
        f"<th>failures</th></tr>{body}</table>"
    )


def evaluation_html(report: dict) -> str:
    """A whole ``demograsp sim evaluate`` report: summary, then every trial."""
    trials = "".join(
        f"<tr><td>{html.escape(t['target'])}</td><td>{t['seed']}</td><td>{'-' if t['area'] is None else t['area']}</td>"
        f"<td>{html.escape(', '.join(t['objects']))}</td>"
        f'<td class="{"ok" if t["success"] else "fail"}">{html.escape(t["reason"])}</td>'
        f"<td>{t['planning_attempts']}</td><td>{t['lifted_m']:.3f}</td><td>{html.escape(t['detail'])}</td></tr>"
        for t in report["trials"]
    )
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>Grasp trials</title>
<style>{_STYLE}</style></head><body>
<h1>Grasp trials: source {html.escape(report["source"])}</h1>
<p>{report["trials_per_object"]} trials per object from seed {report["seed0"]}; success decided by the physics
(lifted clear of the table, between both fingers, held 3 s). Machine: {html.escape(json.dumps(report["machine"]))}.</p>
{summary_table_html(report["summary"])}
<h2>Every trial</h2>
<table><tr><th>target</th><th>seed</th><th>area</th><th>objects</th><th>outcome</th><th>attempts</th>
<th>lifted m</th><th>detail</th></tr>{trials}</table>
</body></html>"""
