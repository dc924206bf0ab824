"""`run --report FILE.html`: a run as one self-contained page to read or send on.

The page holds the outcome table of every episode and, for the first `PICTURED` episodes, the net
with that episode's path drawn over it and the episode's trace plot, each an inline PNG (no file
beside the page, no network). A one-line script counts the pictures the browser could decode into
`data-pictures-shown` on the body, which is what the suite's headless browser reads back.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass
from pathlib import Path

from amp_dsl import files

PICTURED = 10  #: episodes shown with their net and trace (the table has them all)


@dataclass
class Pictured:
    number: int
    result: object   # runtime.results.EpisodeResult, trace dropped
    trace_png: bytes


def trace_picture(result, title: str) -> bytes:
    buffer = io.BytesIO()
    result.trace.plot(buffer, title)
    return buffer.getvalue()


def _png(data: bytes, alt: str, css: str) -> str:
    encoded = base64.b64encode(data).decode("ascii")
    return f'<img class="{css}" alt="{html.escape(alt)}" src="data:image/png;base64,{encoded}">'


def _net_picture(graph, path: list[str]) -> bytes:
    from amp_dsl.graph.drawing import draw

    buffer = io.BytesIO()
    draw(graph, buffer, visited=path)
    return buffer.getvalue()


_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1300px; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.15em; margin-top: 2em; }
.summary { color: #444; } table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.3em 0.8em; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.success { color: #1f7a3a; font-weight: 600; } .failure { color: #b3261e; font-weight: 600; }
.episode { display: flex; flex-wrap: wrap; gap: 1.5em; align-items: flex-start; }
img.net { max-width: 42%; height: auto; border: 1px solid #eee; } img.trace { max-width: 100%; height: auto; }
"""


def write_report(path: Path, model, graph, summary, pictured: list[Pictured]) -> None:
    """Write the page for a finished run (replacing `path` whole, or not at all)."""
    rows = []
    for n, e in enumerate(summary.episodes):
        detail = " &gt; ".join(html.escape(s) for s in e.path)
        if e.reason:
            detail += f"<br>{html.escape(e.reason)}"
        rows.append(f'<tr><td class="num">{n}</td><td class="num">{e.seed}</td>'
                    f'<td class="{"success" if e.outcome == "success" else "failure"}">{e.outcome}</td>'
                    f'<td class="num">{e.duration_s:.3f} s</td><td class="num">{e.peak_force_n:.1f} N</td>'
                    f"<td>{detail}</td></tr>")
    successes = sum(e.outcome == "success" for e in summary.episodes)
    mean = summary.mean_duration_s
    line = (f"{successes} of {len(summary.episodes)} episodes succeeded ({summary.success_rate:.0%})"
            + (f", mean duration of the successes {mean:.2f} s" if mean is not None else ""))
    sections = []
    for shown in pictured:
        e = shown.result
        title = f"Episode {shown.number} (seed {e.seed}): {e.outcome}" + (f", {e.reason}" if e.reason else "")
        sections.append(f'<section id="episode-{shown.number}"><h2>{html.escape(title)}</h2><div class="episode">'
                        + _png(_net_picture(graph, e.path), f"the net, episode {shown.number}'s path drawn over it",
                               "net")
                        + _png(shown.trace_png, f"trace of episode {shown.number}", "trace") + "</div></section>")
    more = len(summary.episodes) - len(pictured)
    if more > 0:
        sections.append(f"<p>{more} more episodes are in the table; their pictures are left out.</p>")
    description = f"<p>{html.escape(model.description)}</p>" if model.description else ""
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(model.name)}: run report</title>
<style>{_STYLE}</style></head>
<body onload="document.body.dataset.picturesShown = [...document.images].filter(i => i.naturalWidth > 0).length">
<h1>{html.escape(model.name)} in {html.escape(summary.world)}</h1>{description}
<p class="summary">{line}.</p>
<table><thead><tr><th>episode</th><th>seed</th><th>outcome</th><th>duration</th><th>peak force</th>
<th>path / reason</th></tr></thead><tbody>
{"".join(rows)}
</tbody></table>
{"".join(sections)}
</body></html>
"""
    files.write_text(path, page)
