"""The screenshots of docs/viewer.md: ``formation view`` of the paper run and of a small sweep, in headless chromium.

Needs Debian's chromium (``apt-get install chromium``) and the ``playwright``
package (the ``test`` extra); nothing is downloaded. Writes
``docs/figures/view.png`` (the paper run at t = 15.5 s, F2 in l-l case 1
about the reference) and ``docs/figures/view-sweep.png`` (60 random starts
under three supervisors, a trial with a contact picked)::

    python benchmarks/view_screenshot.py --json docs/data/view.json

``render`` gives docs/viewer.md's two pictures (``generated`` and
``generated (sweep)`` blocks).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path
from typing import Any

import formation as fm
from _docdata import add_json_option, save, views
from formation.io import write_run
from formation.sweep import Draw, SweepSpec, run_sweep

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"


_view = views(None, "sweep")


def render(results: dict[str, Any], view: str | None) -> str:
    """The picture of the run's page (default view) or of the sweep's (``sweep``)."""
    _view(view)
    if view == "sweep":
        r = results["sweep"]
        return (f"![the view of a sweep: {r['trials']} random starts of the paper scenario under "
                f"{', '.join(r['supervisors'])}, trial {r['selected']} under proposed selected]"
                "(figures/view-sweep.png)")
    return f"![the view of the paper run at t = {results['run']['t']:g} s](figures/view.png)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--out", type=Path, default=FIGURES, help="the folder of the pictures (default docs/figures)")
    add_json_option(ap)
    args = ap.parse_args()
    json_path = None if args.json is None else args.json.resolve()
    from playwright.sync_api import sync_playwright

    out = args.out.resolve()
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        os.chdir(tmp)  # the pages name the folders as given: out/paper, out/sweep-paper
        try:
            results = _shots(p, args.chromium, out, Path(tmp))
        finally:
            os.chdir(here)
    print(out / "view.png", out / "view-sweep.png", sep="\n")
    if json_path is not None:
        save(json_path, results, [out / "view.png", out / "view-sweep.png"])


def _shots(p: Any, chromium: str, out: Path, tmp: Path) -> dict[str, Any]:
    """Both pictures, made in the current folder ``tmp``; what they show."""
    run_dir = write_run(fm.simulate(fm.load_scenario("paper")), Path("out/paper"), figures=False)
    spec = SweepSpec(fm.load_scenario("paper"), trials=60, seed=1, supervisors=("vr-only", "baseline", "proposed"),
                     draw=Draw(radius=(10.0, 40.0)), chunk=60)
    sweep_dir = Path("out/sweep-paper")
    run_sweep(spec, sweep_dir)
    ctx = p.chromium.launch_persistent_context(str(tmp / "profile"), executable_path=chromium,
                                               headless=True, args=FLAGS, offline=True,
                                               viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    page.goto(fm.write_view(run_dir).resolve().as_uri())
    page.wait_for_function("window.formationView !== undefined")
    page.evaluate("window.formationView.setTime(15.5)")
    results: dict[str, Any] = {"run": {"t": page.evaluate("window.formationView.state().t")}}
    page.screenshot(path=str(out / "view.png"), full_page=True)
    page.goto(fm.write_view(sweep_dir).resolve().as_uri())
    page.wait_for_function("window.formationView !== undefined")
    page.evaluate("""() => {
        const v = window.formationView, d = v.data, c = d.columns;
        let r = c.trial.findIndex((t, i) => c.supervisor[i] === "proposed" && c.contact[i]);
        v.select(r < 0 ? 0 : r);
    }""")
    results["sweep"] = {"trials": spec.trials, "supervisors": list(spec.supervisors),
                        "selected": page.evaluate("window.formationView.state().selected.trial")}
    page.screenshot(path=str(out / "view-sweep.png"), full_page=True)
    ctx.close()
    return results


if __name__ == "__main__":
    main()
