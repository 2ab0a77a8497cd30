"""Monte Carlo over random three-robot starts: every supervisor on the same starts.

    python benchmarks/random_starts.py [--trials 1000] [--seed 1] [--gains default|paper]
                                       [--supervisors vr-only baseline ... cbf:L=0.5,margin=1 ...]
                                       [--recheck-dt 0.002] [--json PATH]

Followers start uniformly in an annulus of radii 10-40 m around the paper's
reference, with uniform headings and no initial overlap (distance >= 2D)
(``formation.sampling.random_starts(base, trials, np.random.default_rng(seed))``);
offsets, reference motion and D, d, delta are the paper's. ``--gains
default`` uses the library defaults (K = diag(1, 1), a = 1); ``paper`` the
paper scenario's reproduction gains (slower, so the run is 80 s). All trials
run as one batch per supervisor. A supervisor ``cbf:KEY=VALUE,...`` or
``orca:KEY=VALUE,...`` runs that comparator with those fields of its
parameters (``CBFParams``, ``ORCAParams``) changed.

Prints, per supervisor: contact rate (some pair closer than 2D) with a 95%
Wilson interval, the rate of runs where some pair comes within 2(D + d)
(the paper's collision), the fraction that reach formation (every follower
within 0.5 m of its place at the end), the median time to formation of those
that reach it (the later follower's), the median of each run's smallest
distance, the mean number of switches and the wall time. ``--recheck-dt
DT`` simulates each supervisor's runs with contact again at the step ``DT``
and prints how many still touch, their smallest distances and how many reach
formation. ``--json`` also
writes them for the docs: docs/reproduction.md (1,000 starts) and
docs/supervisors.md (200 starts, and the comparators' settings on seed 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np

import formation as fm
from _docdata import add_json_option, fmt, number, save, table, views
from formation.comparators.cbf import CBF, CBFParams
from formation.comparators.orca import ORCA, ORCAParams
from formation.metrics import FORMATION_TOL, wilson
from formation.sampling import random_starts
from formation.sim import simulate_batch

COMPARATORS: dict[str, tuple[type, type]] = {"cbf": (CBF, CBFParams), "orca": (ORCA, ORCAParams)}
_check_view = views(None, "detail", "settings", "claims", "recheck")


def _value(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text


def supervisor(spec: str) -> tuple[Any, dict[str, Any]]:
    """A registered name, or ``cbf:KEY=VALUE,...`` / ``orca:...``: the supervisor and the changed fields."""
    name, _, rest = spec.partition(":")
    if not rest:
        return name, {}
    if name not in COMPARATORS:
        raise SystemExit(f"random_starts.py: {spec!r}: only {', '.join(COMPARATORS)} take KEY=VALUE settings")
    fields = {}
    for item in rest.split(","):
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"random_starts.py: {spec!r}: expected KEY=VALUE, got {item!r}")
        fields[key.strip()] = _value(value.strip())
    sup_cls, params_cls = COMPARATORS[name]
    return sup_cls(params_cls(**fields)), fields


def _outcome(br: Any) -> tuple[np.ndarray, np.ndarray]:
    """Each run's smallest distance over the pairs, and whether every follower ends in place."""
    iu = np.triu_indices(br.plant.N, 1)
    mins = br.tally.min_distance[:, iu[0], iu[1]].min(axis=1)
    return mins, (br.tally.final_error[:, 1:] < FORMATION_TOL).all(axis=1)


def recheck(plant: Any, sup: Any, runs: np.ndarray, dt: float) -> dict[str, Any]:
    """The runs ``runs`` again at a smaller step ``dt``: how many still touch, how close, how many reach."""
    if not len(runs):
        return {"dt": dt, "starts": 0, "contacts": 0, "min_distance": None, "reached": 0}
    small = dataclasses.replace(plant.take(runs), dt=dt, steps=round(plant.steps * plant.dt / dt))
    mins, reached = _outcome(simulate_batch(small, sup))
    return {"dt": dt, "starts": len(runs), "contacts": int((mins < 2 * small.D).sum()),
            "min_distance": [float(mins.min()), float(mins.max())],
            "reached": int(reached.sum())}


def measure(plant: Any, spec: str, recheck_dt: float | None = None) -> dict[str, Any]:
    """One supervisor on the batch: the numbers of the tables."""
    sup, fields = supervisor(spec)
    t0 = time.perf_counter()
    br = simulate_batch(plant, sup)
    wall = time.perf_counter() - t0
    mins, reached = _outcome(br)
    contact = mins < 2 * plant.D
    ttf = br.tally.time_to_formation(plant.dt)[:, 1:]
    latest = np.where(reached, np.max(np.nan_to_num(ttf, nan=np.inf), axis=1), np.nan)
    lo, hi = wilson(int(contact.sum()), plant.B)
    return {
        "supervisor": spec.partition(":")[0], "settings": fields, "runs": int(plant.B),
        "contacts": int(contact.sum()), "contact_low": float(lo), "contact_high": float(hi),
        "collisions": int((mins <= plant.safety).sum()), "reached": int(reached.sum()),
        "median_time_to_formation": number(float(np.nanmedian(latest))) if reached.any() else None,
        "median_min_distance": float(np.median(mins)), "mean_switches": float(br.tally.switches.sum(axis=1).mean()),
        "wall": wall,
        "recheck": None if recheck_dt is None else recheck(plant, sup, np.flatnonzero(contact), recheck_dt),
    }


def _rate(r: dict[str, Any]) -> str:
    return f"{r['contacts'] / r['runs']:.3f} [{r['contact_low']:.3f}, {r['contact_high']:.3f}]"


def _setting(r: dict[str, Any]) -> str:
    shown = ", ".join(f"`{k} = {v:g}`" if isinstance(v, float) else f"`{k} = {v}`" for k, v in r["settings"].items())
    return shown or "default"


def _claims(rows: dict[str, dict[str, Any]]) -> str:
    """The sentence of docs/reproduction.md that compares ``proposed`` with ``vr-only`` and ``baseline``."""
    p, v, b = rows["proposed"], rows["vr-only"], rows["baseline"]

    def fewer(other: dict[str, Any], what: str) -> str:
        if p["contacts"] == 0 or other["contacts"] == 0:
            return f"{p['contacts']} contacts against {other['contacts']} for {what}"
        ratio = other["contacts"] / p["contacts"]
        return f"{ratio:.1f} times fewer contacts than {what}" if ratio >= 1 else \
            f"{1 / ratio:.1f} times more contacts than {what}"

    reach = {k: r["reached"] / r["runs"] for k, r in (("p", p), ("v", v), ("b", b))}
    sw = b["mean_switches"] / p["mean_switches"] if p["mean_switches"] else float("inf")
    return (f"On these starts the proposed scheme has {fewer(v, 'VR tracking alone')} and {fewer(b, 'the baseline')}; "
            f"it reaches formation in {reach['p']:.1%} of them (VR tracking alone {reach['v']:.1%}, the baseline "
            f"{reach['b']:.1%}) and switches {sw:.1f} times less often than the baseline "
            f"({p['mean_switches']:.2f} against {b['mean_switches']:.2f} per run)." + "".join(
                f" `{c}` touches in {r['contacts'] / r['runs']:.1%} of the starts and reaches formation in "
                f"{r['reached'] / r['runs']:.1%}." for c, r in rows.items() if c in ("cbf", "orca")))


def render(results: dict[str, Any], view: str | None) -> str:
    """The block of the docs: the table (``None``), with more columns (``detail``), settings, or the claims."""
    _check_view(view)
    rows = results["rows"]
    if view == "claims":
        return _claims({r["supervisor"]: r for r in rows if not r["settings"]})
    if view == "recheck":
        rc = [r for r in rows if r["recheck"] is not None]
        return table(
            ["supervisor", "starts with contact", f"at dt = {rc[0]['recheck']['dt']:g} s: still in contact",
             "their min distance [m]", "reach formation"],
            [[f"`{r['supervisor']}`" + (", " + _setting(r) if r["settings"] else ""), str(r["contacts"]),
              str(r["recheck"]["contacts"]),
              "-" if not r["recheck"]["starts"] else "{:.2f}-{:.2f}".format(*r["recheck"]["min_distance"]),
              str(r["recheck"]["reached"])] for r in rc])
    if view == "settings":
        cells = []
        for r in rows:
            s = _setting(r)
            cell = [s, f"{r['contacts'] / r['runs']:.2f}", f"{r['reached'] / r['runs']:.2f}"]
            cells.append([f"**{c}**" for c in cell] if s == "default" else cell)
        return table([f"`{rows[0]['supervisor']}` setting", "contact", "reach"], cells)
    if view == "detail":
        return table(
            ["supervisor", "contact rate [95% CI]", "`rho <= 2(D + d)`", "reach formation",
             "median time to formation [s]", "median min distance [m]", "wall [s]"],
            [[f"`{r['supervisor']}`" + (", " + _setting(r) if r["settings"] else ""), _rate(r),
              f"{r['collisions'] / r['runs']:.3f}", f"{r['reached'] / r['runs']:.3f}",
              fmt(r["median_time_to_formation"], ".2f"), f"{r['median_min_distance']:.2f}", f"{r['wall']:.1f}"]
             for r in rows])
    return table(
        ["supervisor", "contact rate [95% CI]", "reach formation", "median time to formation [s]", "mean switches"],
        [[r["supervisor"] + (": " + _setting(r) if r["settings"] else ""), _rate(r), f"{r['reached'] / r['runs']:.3f}",
          fmt(r["median_time_to_formation"], ".2f"), f"{r['mean_switches']:.2f}"] for r in rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gains", choices=("default", "paper"), default="default")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--supervisors", nargs="*", default=["vr-only", "baseline", "proposed", "cbf", "orca"])
    ap.add_argument("--recheck-dt", type=float, default=None, metavar="DT",
                    help="simulate each supervisor's runs with contact again at this smaller step")
    add_json_option(ap)
    args = ap.parse_args()
    base = fm.load_scenario("paper")
    if args.gains == "default":
        base = dataclasses.replace(base, gains=fm.Gains())
        duration = 40.0
    else:
        duration = 80.0
    base = base.with_options(dt=args.dt, duration=duration)
    plant = random_starts(base, args.trials, np.random.default_rng(args.seed))
    print(
        f"{args.trials} random starts, seed {args.seed}, gains {args.gains} "
        f"(vr={list(base.gains.vr)}, ll={list(base.gains.ll)}), {duration:g} s at dt={args.dt:g}"
    )
    rows = []
    for spec in args.supervisors:
        rows.append(measure(plant, spec, args.recheck_dt))
        print(render({"rows": rows[-1:]}, "detail").splitlines()[-1], flush=True)
    results = {"trials": args.trials, "seed": args.seed, "gains": args.gains, "dt": args.dt,
               "duration": duration, "rows": rows}
    print()
    print(render(results, None))
    if args.recheck_dt is not None:
        print(render(results, "recheck"))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
