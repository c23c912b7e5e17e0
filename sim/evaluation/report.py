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


def bar_chart_svg(values: dict[str, float], title: str, unit: str = "%", top: float | None = None) -> str:
    """A small horizontal bar chart (inline SVG, no plotting library)."""
    top = top if top is not None else max([*values.values(), 1e-9])
    rows = []
    for k, (label, v) in enumerate(values.items()):
        w = 300 * (v / top if top else 0)
        y = 22 * k + 20
        rows.append(
            f'<text x="0" y="{y + 12}" font-size="12">{html.escape(label)}</text>'
            f'<rect x="170" y="{y}" width="{w:.1f}" height="16" fill="#4a8"/>'
            f'<text x="{175 + w:.1f}" y="{y + 12}" font-size="12">{v:.1f}{html.escape(unit)}</text>'
        )
    height = 22 * len(values) + 30
    return (
        f'<svg width="560" height="{height}" xmlns="http://www.w3.org/2000/svg">'
        f'<text x="0" y="12" font-size="13" font-weight="bold">{html.escape(title)}</text>{"".join(rows)}</svg>'
    )


def histogram_svg(samples: Sequence[float], title: str, unit: str = "s", bins: int = 12) -> str:
    """A histogram of ``samples`` as inline SVG."""
    values = [float(v) for v in samples]
    if not values:
        return ""
    lo, hi = min(values), max(values)
    span = (hi - lo) or 1.0
    counts = [0] * bins
    for v in values:
        counts[min(bins - 1, int((v - lo) / span * bins))] += 1
    most = max(counts)
    bars = "".join(
        f'<rect x="{20 + 30 * i}" y="{140 - 110 * c / most:.1f}" width="26" height="{110 * c / most:.1f}" fill="#48a"/>'
        for i, c in enumerate(counts)
    )
    return (
        f'<svg width="420" height="170" xmlns="http://www.w3.org/2000/svg">'
        f'<text x="0" y="12" font-size="13" font-weight="bold">{html.escape(title)}</text>{bars}'
        f'<text x="20" y="160" font-size="11">{lo:.3g} {unit}</text>'
        f'<text x="330" y="160" font-size="11">{hi:.3g} {unit}</text></svg>'
    )


def evaluation_html(report: dict, images_dir=None) -> str:
    """A whole ``demograsp sim evaluate`` report: summary, plots, every trial with its grasp picture."""
    from pathlib import Path

    method = report.get("method", report.get("source", "?"))
    rows = [r for r in report["summary"] if r["object"] != "mean"]
    success = bar_chart_svg(
        {r["object"]: r["success_rate_pct"] for r in rows}, f"success per object ({method})", top=100.0
    )
    attempts = bar_chart_svg(
        {r["object"]: r["mean_planning_attempts"] for r in rows}, "mean planning attempts", unit=""
    )
    perception = histogram_svg(
        [t["timings_s"].get("perception", 0.0) for t in report["trials"]], "perception latency per trial"
    )
    planning = histogram_svg([t["timings_s"].get("planning", 0.0) for t in report["trials"]], "planning time per trial")

    def picture(t) -> str:
        if images_dir is None:
            return ""
        name = f"{t['target']}_seed{t['seed']}.png"
        if not (Path(images_dir) / name).is_file():
            return "-"
        rel = f"{Path(images_dir).name}/{name}"
        return f'<a href="{rel}"><img src="{rel}" width="160"></a>'

    trials = "".join(
        f"<tr><td>{html.escape(t['target'])}</td><td>{t['seed']}</td><td>{'-' if t['area'] is None else t['area']}</td>"
        f"<td>{html.escape(', '.join(t['objects']))}</td>"
        f'<td class="{"ok" if t["success"] else "fail"}">{html.escape(t["reason"])}</td>'
        f"<td>{t['planning_attempts']}</td><td>{t['lifted_m']:.3f}</td><td>{html.escape(t['detail'])}</td>"
        f"<td>{picture(t)}</td></tr>"
        for t in report["trials"]
    )
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>Grasp trials</title>
<style>{_STYLE}</style></head><body>
<h1>Grasp trials: method {html.escape(method)}</h1>
<p>{report["trials_per_object"]} trials per object from seed {report["seed0"]}; success decided by the physics
(lifted clear of the table, between both fingers, held 3 s). Machine: {html.escape(json.dumps(report["machine"]))}.</p>
{summary_table_html(report["summary"])}
<p>{success} {attempts}</p><p>{perception} {planning}</p>
<h2>Every trial (pictures at the moment the fingers close)</h2>
<table><tr><th>target</th><th>seed</th><th>area</th><th>objects</th><th>outcome</th><th>attempts</th>
<th>lifted m</th><th>detail</th><th>grasp</th></tr>{trials}</table>
</body></html>"""
