"""The view pages in a real headless browser (Debian's chromium, driven by Playwright).

Each page is loaded from ``file://`` with the network off. What is drawn is
checked against the saved files read by pandas: the robots' poses at the
sample the slider is moved to (``window.formationView.state()`` and the
"at the cursor" table), the pixels of the canvas at each body (its mode's
colour, from the supervisor's mode table), contacts, the event list, the
charts, zoom and pan (the camera's transform), play; on a sweep's page a
click on a dot of the start map must select that trial and show the command
that replays it, which is then run. Skipped, saying why, without
``/usr/bin/chromium`` or the ``playwright`` package (``.ci/run`` installs
chromium; the ``test`` extra has playwright).
"""

from __future__ import annotations

import math
import shlex
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import formation as fm
from _main import run_main
from formation.io import read_run, write_run

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]

if not CHROMIUM.exists():
    pytest.skip(f"no browser: {CHROMIUM} is missing (apt-get install chromium chromium-driver; .ci/run does)",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="the playwright package is missing (pip install playwright)")


@pytest.fixture(scope="module")
def browser():
    """A fresh chromium (its own user-data-dir), offline: nothing but file:// is reachable."""
    with sync_api.sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=FLAGS, viewport={"width": 1400, "height": 1000},
            offline=True,
        )
        try:
            yield ctx
        finally:
            ctx.close()


class Page:
    """A loaded page, with the errors its scripts reported."""

    def __init__(self, ctx, html: Path) -> None:
        self.errors: list[str] = []
        self.page = ctx.new_page()
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.goto(html.resolve().as_uri())
        self.page.wait_for_function("window.formationView !== undefined")

    def state(self) -> dict:
        return self.page.evaluate("window.formationView.state()")

    def frames(self, n: int = 2) -> None:
        """Let the page draw ``n`` animation frames."""
        self.page.evaluate("n => new Promise(r => { const f = k => k ? requestAnimationFrame(() => f(k - 1)) : r(); "
                           "f(n); })", n)

    def pixel(self, canvas: str, px: float, py: float) -> tuple[int, int, int]:
        """The colour of the canvas at CSS pixel (px, py)."""
        return tuple(self.page.evaluate(
            "([id, x, y]) => { const c = document.getElementById(id), d = window.devicePixelRatio || 1; "
            "return Array.from(c.getContext('2d').getImageData(Math.floor(x * d), Math.floor(y * d), 1, 1).data)"
            ".slice(0, 3); }", [canvas, px, py]))

    def close(self) -> None:
        assert self.errors == [], self.errors
        self.page.close()


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("browser")
    sc = fm.load_scenario("paper").with_options(duration=20.0)
    folders = {sup: write_run(fm.simulate(sc, sup), d / sup, figures=False) for sup in ("proposed", "vr-only")}
    for f in folders.values():
        fm.write_view(f)
    return folders


def _rows(folder: Path) -> dict[str, pd.DataFrame]:
    df = pd.read_csv(folder / "trajectory.csv", dtype={"robot": str, "mode": str}, keep_default_na=False)
    return {n: g.reset_index(drop=True) for n, g in df.groupby("robot", sort=False)}


def _hex(c: str) -> tuple[int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)


def _to_px(view: dict, x: float, y: float) -> tuple[float, float]:
    return view["width"] / 2 + (x - view["cx"]) * view["scale"], view["height"] / 2 - (y - view["cy"]) * view["scale"]


def test_the_slider_draws_the_saved_sample(browser, runs):
    folder = runs["proposed"]
    rows = _rows(folder)
    run = read_run(folder)
    colour = {m.name: m.color for m in run.modes}
    D = run.D
    page = Page(browser, folder / "view.html")
    for k in (0, 470, 1550, len(rows["R"]) - 1):
        page.page.locator("#slider").fill(str(k))
        s = page.state()
        assert s["k"] == k and s["sample"] == k and s["t"] == rows["R"]["t"][k]
        for r in s["robots"]:
            row = rows[r["name"]].iloc[k]
            assert (r["x"], r["y"], r["theta"], r["mode"]) == (row["x"], row["y"], row["theta"], row["mode"])
            px, py = _to_px(s["view"], row["x"], row["y"])
            assert (r["px"], r["py"]) == pytest.approx((px, py), abs=1e-6)
            # the body: filled with the mode's colour on both sides of the heading line
            off = 0.55 * D * s["view"]["scale"]
            for side in (1, -1):
                qx = px - side * off * math.sin(row["theta"])
                qy = py - side * off * math.cos(row["theta"])
                assert page.pixel("map", qx, qy) == _hex(colour[row["mode"]]), (k, r["name"], side)
        cells = page.page.locator("#robots tbody tr").all_inner_texts()
        for text, name in zip(cells, run.names, strict=True):
            row = rows[name].iloc[k]
            values = [f"{row[c]:.3f}" for c in ("x", "y", "theta", "v", "omega")]
            assert text.split("\t") == [name, row["mode"], *values]
    page.page.screenshot(path=str(folder / "screenshot.png"))
    assert (folder / "screenshot.png").stat().st_size > 20_000
    page.close()


def test_play_advances_and_pause_stops(browser, runs):
    page = Page(browser, runs["proposed"] / "view.html")
    times = _rows(runs["proposed"])["R"]["t"].to_numpy()
    page.page.select_option("#speed", "8")
    assert page.state()["speed"] == 8 and not page.state()["playing"]
    page.page.click("#play")
    page.page.wait_for_function("window.formationView.state().k > 20", timeout=60_000)
    s = page.state()
    assert s["playing"] and s["t"] == times[s["k"]]
    page.page.click("#play")
    k = page.state()["k"]
    page.frames(3)
    s = page.state()
    assert not s["playing"] and s["k"] == k
    page.page.keyboard.press("ArrowRight")
    assert page.state()["k"] == k + 1
    page.close()


def test_wheel_zooms_about_the_pointer_and_drag_pans(browser, runs):
    page = Page(browser, runs["proposed"] / "view.html")
    page.page.locator("#slider").fill("800")
    box = page.page.locator("#map").bounding_box()
    cx, cy = round(box["x"] + 300), round(box["y"] + 200)  # whole client pixels: events carry no fractions
    mx, my = cx - box["x"], cy - box["y"]
    before = page.state()
    v = before["view"]
    wx, wy = v["cx"] + (mx - v["width"] / 2) / v["scale"], v["cy"] - (my - v["height"] / 2) / v["scale"]
    page.page.mouse.move(cx, cy)
    page.page.mouse.wheel(0, -400)
    page.page.wait_for_function(f"window.formationView.state().view.scale > {v['scale'] * 1.2}")
    v2 = page.state()["view"]
    assert v2["cx"] + (mx - v2["width"] / 2) / v2["scale"] == pytest.approx(wx, abs=1e-6)
    assert v2["cy"] - (my - v2["height"] / 2) / v2["scale"] == pytest.approx(wy, abs=1e-6)
    zoomed = page.state()["robots"]
    page.page.mouse.down()
    page.page.mouse.move(cx + 40, cy + 25, steps=5)
    page.page.mouse.up()
    for a, b in zip(zoomed, page.state()["robots"], strict=True):
        assert (b["px"] - a["px"], b["py"] - a["py"]) == pytest.approx((40.0, 25.0), abs=1e-6)
    page.page.dblclick("#map")
    assert page.state()["view"]["scale"] == pytest.approx(v["scale"], rel=1e-9)
    page.close()


def test_events_and_charts_go_to_their_time(browser, runs):
    folder = runs["proposed"]
    times = _rows(folder)["R"]["t"].to_numpy()
    events = pd.read_csv(folder / "events.csv", keep_default_na=False)
    page = Page(browser, folder / "view.html")
    rows = page.page.locator("#events tbody tr")
    assert rows.count() == len(events)
    for n in (1, len(events) - 1):
        rows.nth(n).click()
        t_event = float(events["t"][n])
        assert page.state()["t"] == times[np.argmin(np.abs(times - t_event))]
        assert "current" in (rows.nth(n).get_attribute("class") or "")
    charts = page.page.locator("#charts canvas")
    assert charts.count() == 3  # distances, v, omega
    for c in range(3):
        g = page.state()["charts"][c]
        target = 12.34
        x = g["left"] + (target - g["t0"]) / (g["t1"] - g["t0"]) * (g["right"] - g["left"])
        box = charts.nth(c).bounding_box()
        page.page.mouse.click(box["x"] + x, box["y"] + (g["top"] + g["bottom"]) / 2)
        assert abs(page.state()["t"] - target) <= (times[1] - times[0]) + 1e-9
    page.close()


def test_contacts_are_marked(browser, runs):
    folder = runs["vr-only"]
    rows = _rows(folder)
    D = read_run(folder).D
    names = list(rows)
    xy = {n: rows[n][["x", "y"]].to_numpy() for n in names}
    pairs = {(a, b): np.hypot(*(xy[a] - xy[b]).T) for i, a in enumerate(names) for b in names[i + 1:]}
    k = int(np.argmin(pairs[("F1", "F2")]))
    expected = sorted((a, b) for (a, b), d in pairs.items() if d[k] < 2 * D)
    assert expected, "vr-only makes contact"
    page = Page(browser, folder / "view.html")
    page.page.locator("#slider").fill(str(k))
    s = page.state()
    assert sorted((c["a"], c["b"]) for c in s["contacts"]) == expected
    assert "contact" in page.page.locator("#summary .bad").inner_text()
    listed = [t for t in page.page.locator("#events tbody tr").all_inner_texts() if "\tcontact\t" in t]
    assert listed  # contact intervals in the event list
    far = int(np.argmax(pairs[("F1", "F2")]))
    page.page.locator("#slider").fill(str(far))
    assert all(d[far] >= 2 * D for d in pairs.values()) == (page.state()["contacts"] == [])
    page.close()


# ---------------------------------------------------------------------------------------------------------------
# A sweep's page
# ---------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    pytest.importorskip("pyarrow")
    from formation.sweep import Draw, SweepSpec, run_sweep

    out = tmp_path_factory.mktemp("browser-sweep") / "sw"
    spec = SweepSpec(fm.load_scenario("paper").with_options(duration=6.0), trials=8, seed=4,
                     supervisors=("baseline", "proposed"), draw=Draw(radius=(10.0, 35.0)), chunk=4)
    run_sweep(spec, out)
    fm.write_view(out)
    return out


def test_a_click_on_the_start_map_gives_the_command_that_opens_the_trial(browser, sweep_dir, capsys):
    df = pd.read_parquet(sweep_dir / "results.parquet")
    page = Page(browser, sweep_dir / "view.html")
    page.page.select_option("#map-sup", "proposed")
    page.page.select_option("#map-follower", label="F1")
    view = page.state()["view"]
    g = df[df["supervisor"] == "proposed"].reset_index(drop=True)
    pts = np.array([_to_px(view, x, y) for x, y in zip(g["x1"] - g["x0"], g["y1"] - g["y0"], strict=True)])
    gaps = [np.sort(np.hypot(*(pts - p).T))[1] for p in pts]
    n = int(np.argmax(gaps))  # the trial whose dot stands most apart
    assert gaps[n] > 12
    box = page.page.locator("#startmap").bounding_box()
    page.page.mouse.click(box["x"] + pts[n][0], box["y"] + pts[n][1])
    sel = page.state()["selected"]
    row = g.iloc[n]
    assert (sel["trial"], sel["supervisor"]) == (row["trial"], "proposed")
    replay_line, view_line = page.page.locator("#command").inner_text().strip().splitlines()
    argv = shlex.split(replay_line)
    assert argv == ["formation", "replay", str(sweep_dir.resolve()), "--trial", str(row["trial"]),
                    "--supervisor", "proposed"]
    code, _, err = run_main([*argv[1:], "--no-figures"], capsys)
    assert code == 0, err
    view_argv = shlex.split(view_line)
    assert view_argv[:2] == ["formation", "view"]
    run = read_run(view_argv[2])
    assert run.summary["min_distance_overall"] == pytest.approx(row["min_distance"], abs=1e-8)
    assert run.summary["switches"] == row["switches"]
    assert run_main(view_argv[1:], capsys)[0] == 0 and (Path(view_argv[2]) / "view.html").is_file()
    page.close()


def test_the_table_sorts(browser, sweep_dir):
    df = pd.read_parquet(sweep_dir / "results.parquet")
    page = Page(browser, sweep_dir / "view.html")
    assert [(r["trial"], r["supervisor"]) for r in page.state()["rows"]] == list(
        zip(*(df.sort_values(["trial", "supervisor"], kind="stable")[c] for c in ("trial", "supervisor")), strict=True))
    header = page.page.locator('#rows th[data-key="min_distance"]')
    header.click()
    got = [df.loc[r["row"], "min_distance"] for r in page.state()["rows"]]
    assert got == sorted(df["min_distance"]) and len(got) == len(df)
    header.click()
    assert [df.loc[r["row"], "min_distance"] for r in page.state()["rows"]] == sorted(df["min_distance"], reverse=True)
    page.page.select_option("#table-sup", "baseline")
    assert {r["supervisor"] for r in page.state()["rows"]} == {"baseline"}
    page.page.locator("#rows tbody tr").first.click()
    assert page.state()["selected"]["supervisor"] == "baseline"
    page.close()
