"""``formation check``: validate a scenario or a sweep spec and print a one-screen summary."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from formation.cli_process import shown
from formation.scenario import Scenario, ScenarioError, load_scenario
from formation.sweep.spec import SweepSpec

__all__ = ["check"]


def check(
    path: Annotated[
        str, typer.Argument(metavar="SCENARIO|SPEC", help="Scenario or sweep spec: a .toml file or a built-in name.")
    ],
) -> None:
    """Validate a scenario or a sweep spec and print a one-screen summary.

    Python: ``load_scenario(S)`` (raises ScenarioError) and ``Scenario.warnings()``, or ``load_sweep_spec(S)``.
    """
    from formation.scenario import builtin_scenarios
    from formation.scenarios import builtin_files
    from formation.sweep import builtin_sweeps, is_sweep_spec, load_sweep_spec

    if is_sweep_spec(path):
        spec = load_sweep_spec(path)
        try:
            spec.check_fields()
        except ValueError as err:
            raise ScenarioError(str(path), *str(err).split(": ", 1)) from None
        typer.echo(f"{shown(path)}: ok — sweep spec, {spec.trials:,} trials x {len(spec.supervisors)} supervisors")
        _spec_lines(spec)
        _scenario_lines(spec.base, "  base scenario", spec.supervisors)
        if path in builtin_scenarios() and path in builtin_sweeps():
            typer.echo(f"  note: {path!r} is also a built-in scenario (formation run {path}); this checked the sweep "
                       f"spec; formation check {builtin_files()[path]} checks the scenario")
    else:
        sc = load_scenario(path)
        typer.echo(f"{shown(sc.source)}: ok — scenario {sc.name!r}, supervisor {sc.supervisor}")
        _scenario_lines(sc, "")


def _spec_lines(spec: SweepSpec) -> None:
    """The sweep's own lines: supervisors, seed, chunks and what is drawn."""
    d = spec.draw
    typer.echo(f"  supervisors: {', '.join(spec.supervisors)}")
    typer.echo(f"  seed={spec.seed} chunk={spec.chunk} trials ({math.ceil(spec.trials / spec.chunk):,} chunks)")
    offsets = f"one of {len(d.offsets)} offset sets" if d.offsets else "the base scenario's offsets"
    gains = ", ".join(f"{k} in {list(v)}" for k, v in (("vr", d.vr), ("ll", d.ll)) if v is not None)
    where = "the reference's start" if d.around == "reference" else "their places"
    typer.echo(f"  draw: starts at {d.radius[0]:g}-{d.radius[1]:g} m from {where}, heading in [{d.heading[0]:.3g}, "
               f"{d.heading[1]:.3g}] rad, {offsets}, {gains or 'the base gains'}")
    if (f := d.obstacles) is not None:
        fields = math.ceil((spec.trials // max(len(d.levels), 1)) / f.share)
        x0, y0, x1, y1 = f.area
        typer.echo(f"  obstacles: {fields:,} fields (one per {f.share:,} draws) of {f.circles} circles (radius "
                   f"{f.radius[0]:g}-{f.radius[1]:g} m) and {f.polygons} polygons ({f.sides} vertices "
                   f"{f.size[0]:g}-{f.size[1]:g} m from the centre), centres in x {x0:g}..{x1:g}, y {y0:g}..{y1:g}; "
                   f"{f.clearance:g} m beyond D from the starts' region and the reference's path, {f.spacing:g} m "
                   "apart; every field drawn")
    if d.levels:
        typer.echo(f"  levels: {len(d.levels)}, each on the same {spec.trials // len(d.levels):,} starts "
                   f"(trial k: level k mod {len(d.levels)})")
        said = set(spec.base.warnings())  # the base's own are said under it
        for k, ((_, sc), level) in enumerate(zip(spec.bases(), d.levels, strict=True)):
            typer.echo(f"    [{k}] {level.label}")
            for w in sc.warnings():
                if w not in said:
                    typer.echo(f"        warning: {w}")


def _scenario_lines(sc: Scenario, title: str, supervisors: tuple[str, ...] = ()) -> None:
    """The lines of a scenario: robot, time grid, gains, robots and warnings (under ``title`` if given); the
    groups if its supervisor (or one of a sweep's ``supervisors``) is ``groups``."""
    rp, sp = sc.robot, sc.sim
    if title:
        typer.echo(f"{title}: {sc.name!r} ({shown(sc.source)})")
    pad = "    " if title else "  "
    limits = "".join(f" {k}={v:g}" for k, v in (("v_max", rp.v_max), ("omega_max", rp.omega_max),
                                                 ("comm_range", rp.comm_range)) if math.isfinite(v))
    typer.echo(
        f"{pad}robot: D={rp.D:g} d={rp.d:g} delta={rp.delta:g}{limits}  collision at rho <= {rp.safety:g} m, "
        f"contact at < {2 * rp.D:g} m"
    )
    typer.echo(f"{pad}sim: duration={sp.duration:g} s dt={sp.dt:g} s ({sp.steps} steps), save_every={sp.save_every}, "
               f"backend={sp.backend}")
    typer.echo(f"{pad}gains: vr={list(sc.gains.vr)} ll={list(sc.gains.ll)}")
    ref = sc.reference
    typer.echo(f"{pad}{ref.name} (reference): pose={list(ref.pose)} velocity={list(ref.velocity)}")
    if ref.waypoints:
        typer.echo(f"{pad}  waypoints={[list(w) for w in ref.waypoints]} turn_radius={ref.turn_radius:g}")
    for k, f in enumerate(sc.followers, start=1):
        typer.echo(f"{pad}{f.name} (priority {k}): pose={list(f.pose)} offset (r, l)={list(f.offset)}")
    for o, name in zip(sc.obstacles, sc.obstacle_names, strict=True):
        shape = ", ".join(f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in o.shape().items()
                          if k not in ("kind", "name"))
        typer.echo(f"{pad}{name} (obstacle, {o.kind}): {shape}")
    for table in ("control", "noise", "disturbance", "comm"):
        values = getattr(sc, table)
        if values != type(values)():
            typer.echo(f"{pad}[{table}]: " + " ".join(f"{k}={v}" for k, v in values.as_dict().items()))
    _region_line(sc, pad)
    _groups_line(sc, pad, supervisors or (sc.supervisor,))
    for form in sc.formations:
        typer.echo(f"{pad}{form.name} (formation): offsets (r, l)={[list(o) for o in form.offsets]}")
    plant = sc.to_plant()
    if plant.plan is not None:
        names = sc.formation_names
        done = [f"{names[f]} at t = {k * sp.dt:g} s" for k, f in plant.plan.changes(0)]
        typer.echo(f"{pad}formation changes ({sc.change.assign} assignment): from {names[0]}, "
                   f"{', then '.join(done) if done else 'none within the run'}")
    for w in sc.warnings():
        typer.echo(f"{pad}warning: {w}")


def _region_line(sc: Scenario, pad: str) -> None:
    """``[supervisor.filter] region = "auto"``: the region it takes and the bounds it comes from."""
    from formation.safety.robust import plant_bound
    from formation.supervisor.base import name_parts

    params = dict(sc.supervisor_params).get("filter")
    if params is None or params.region != "auto" or "filter" not in name_parts(sc.supervisor)[1:]:
        return
    b = plant_bound(sc.to_plant())
    said = (f"{b.region:.4g} m = 2 eps + e_p (pose error e_p = {b.position:.3g} m, e_theta = {b.heading:.3g} rad; "
            f"along a step eps = {b.arc:.3g} m)"
            if not b.why else f"no bound ({b.why})")
    typer.echo(f'{pad}[supervisor.filter] region = "auto": {said}')


def _groups_line(sc: Scenario, pad: str, supervisors: tuple[str, ...]) -> None:
    """``groups``: its groups (leader first), the units' radius ``D_unit`` and their collision threshold."""
    from formation.supervisor.groups import DEFAULT_GROUPS, group_members, unit_radius

    if not any(s.split("+")[0] == "groups" for s in supervisors):
        return
    p = dict(sc.supervisor_params).get("groups", DEFAULT_GROUPS)
    plant = sc.to_plant()
    groups = group_members(plant.N, p.size, p.reference)
    radius = float(unit_radius(plant.take(0), groups)[0])
    shown_groups = " | ".join(" ".join(plant.names[i] for i in g) for g in groups)
    typer.echo(f"{pad}groups (size={p.size}, reference={p.reference}, members_see={p.members_see}): {shown_groups}; "
               f"units of radius D_unit = {radius:.4g} m collide at rho <= {2 * (radius + sc.robot.d):.4g} m")
