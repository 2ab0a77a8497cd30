"""One self-contained HTML page: the skeleton, the stylesheet and scripts of ``assets/``, the data as inline JSON.

Nothing on the page is fetched: no script, style, font or image from
elsewhere, so it opens from disk with no network. The data goes into a
``<script type="application/json">`` block with ``<``, ``>`` and ``&``
escaped (a robot named ``</script>`` stays text), and the scripts put every
name on the page as text, never as HTML.
"""

from __future__ import annotations

import html
import json
from importlib import resources
from typing import Any

__all__ = ["DATA_ID", "embedded_data", "render"]

#: The id of the ``<script type="application/json">`` block holding the page's data.
DATA_ID = "formation-data"

_RUN_BODY = """<header><h1 id="title"></h1><p id="summary"></p></header>
<main class="run-grid">
<div>
<div class="panel">
<canvas id="map" aria-label="map of the robots at the time cursor"></canvas>
<div class="controls">
<button id="play" type="button">play</button>
<input id="slider" type="range" min="0" max="0" step="1" value="0" aria-label="time">
<span id="clock"></span>
<label>speed <select id="speed">
<option value="0.25">0.25x</option><option value="0.5">0.5x</option><option value="1" selected>1x</option>
<option value="2">2x</option><option value="4">4x</option><option value="8">8x</option><option value="16">16x</option>
<option value="32">32x</option></select></label>
<button id="fit" type="button">fit</button>
</div>
<div id="legend" class="legend"></div>
<p class="hint">Wheel: zoom, drag: pan, double click: fit. Space: play or pause, arrow keys: one sample.
Bodies (radius D) are filled with the colour of their mode, with a line along the heading; dashed: the safety
circle (radius D + d). Red rings: contact (closer than 2D).</p>
</div>
<div class="panel" id="charts"></div>
</div>
<aside class="panel">
<h2>Events</h2>
<p class="hint">Click an event to go to its time.</p>
<div class="scroll"><table id="events"><thead><tr><th class="num">t [s]</th><th>robot</th><th>event</th><th>case</th>
<th>other</th><th></th></tr></thead><tbody></tbody></table></div>
<h2>At the cursor</h2>
<table id="robots"><thead><tr><th>robot</th><th>mode</th><th class="num">x</th><th class="num">y</th>
<th class="num">theta</th></tr></thead><tbody></tbody></table>
</aside>
</main>
"""

_SWEEP_BODY = """<header><h1 id="title"></h1><p id="summary"></p></header>
<main>
<div class="panel">
<h2>Per supervisor</h2>
<table id="persup"><thead><tr><th>supervisor</th><th class="num">runs</th><th class="num">contact rate</th>
<th class="num">reached rate</th><th class="num">median min distance [m]</th><th class="num">failed</th></tr></thead>
<tbody></tbody></table>
</div>
<div class="sweep-grid">
<div class="panel">
<div class="controls"><label>supervisor <select id="map-sup"></select></label>
<label>follower <select id="map-follower"></select></label><button id="fit" type="button">fit</button></div>
<canvas id="startmap" aria-label="start positions of the trials"></canvas>
<div id="legend" class="legend"></div>
<p class="hint">One dot per trial: where the follower started, relative to the reference's start, coloured by
outcome. Click a dot (or a row) for the commands that open its run. Wheel: zoom, drag: pan, double click: fit.</p>
</div>
<div class="panel">
<h2>Selected trial</h2>
<div id="selected"><p class="hint">Click a dot of the start map or a row of the table.</p></div>
<div class="controls"><label>rows of <select id="table-sup"></select></label><span id="count"></span>
<span class="hint">click a column to sort</span></div>
<div class="scroll" style="max-height: 460px"><table id="rows"><thead><tr></tr></thead><tbody></tbody></table></div>
<div class="pager"><button id="prev" type="button">previous</button><span id="page"></span>
<button id="next" type="button">next</button></div>
</div>
</div>
</main>
"""


def _asset(name: str) -> str:
    return resources.files("formation.view").joinpath("assets", name).read_text("utf-8")


def embedded_data(data: dict[str, Any]) -> str:
    """``data`` as the text of the page's JSON block: strict JSON (no NaN), ASCII, with ``<``, ``>``, ``&`` escaped."""
    text = json.dumps(data, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render(data: dict[str, Any]) -> str:
    """The page of ``data`` (:func:`formation.view.data.run_data` or :func:`~formation.view.data.sweep_data`)."""
    kind = data["kind"]
    body, script = (_RUN_BODY, "run.js") if kind == "run" else (_SWEEP_BODY, "sweep.js")
    title = html.escape(f"formation view: {data.get('title', '')}")
    return "".join([
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n",
        f"<meta name=\"generator\" content=\"formation view ({kind})\">\n",
        f"<title>{title}</title>\n<style>\n", _asset("view.css"), "</style>\n</head>\n<body>\n",
        body,
        f"<script type=\"application/json\" id=\"{DATA_ID}\">", embedded_data(data), "</script>\n",
        "<script>\n", _asset("common.js"), "</script>\n",
        "<script>\n", _asset(script), "</script>\n",
        "</body>\n</html>\n",
    ])
