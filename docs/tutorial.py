# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial: the paper's scenario, a safety filter and a small sweep
#
# This notebook simulates the paper's scenario (a reference robot and two
# followers) under the paper's supervisor, `proposed`, and under the same
# supervisor wrapped in the safety filter, `proposed+filter`; plots the
# distances between the robots; and runs 50 random starts under both.
#
# It is a plain Python file in jupytext's percent format: `python tutorial.py`
# runs it (the figures and the sweep go to the current folder), and Jupyter
# with jupytext opens it as a notebook. It needs
# `pip install 'formation-control[parquet]'` for the sweep's results file.

# %%
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np

import formation as fm
from formation.sweep import run_sweep

# %% [markdown]
# ## The scenario
#
# `load_scenario` takes a built-in name (`formation scenarios` lists them) or
# the path of a TOML file. The robots' bodies touch when the distance of two
# centres falls to `2D`; the supervisors keep `2(D + d)` as their clearance.

# %%
sc = fm.load_scenario("paper")
names = [sc.reference.name, *(f.name for f in sc.followers)]
print(sc.name, names, "D =", sc.robot.D, "d =", sc.robot.d)

# %% [markdown]
# ## Two runs
#
# `simulate` returns a `Run`: the saved times `t`, the states `q`
# (`q[..., :3]` is each robot's pose), the commands `u`, the modes and the
# events, and `summary`, what `summary.json` holds.

# %%
runs = {name: fm.simulate(sc, name) for name in ("proposed", "proposed+filter")}
for name, run in runs.items():
    s = run.summary
    print(f"{name:16s} contact={s['contact']}  closest pair {s['min_distance_overall']:.2f} m  "
          f"in formation at {s['time_to_formation']} s")

# %% [markdown]
# ## Distances
#
# The distance of every pair of robots over time, computed from the poses,
# with the contact distance `2D` and the clearance `2(D + d)` drawn as lines.

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
for ax, (name, run) in zip(axes, runs.items(), strict=True):
    xy = run.pose[..., :2]
    for i in range(len(run.names)):
        for j in range(i + 1, len(run.names)):
            ax.plot(run.t, np.linalg.norm(xy[:, i] - xy[:, j], axis=-1), label=f"{run.names[i]}-{run.names[j]}")
    ax.axhline(2 * sc.robot.D, color="k", lw=0.8, ls="--", label="2D (contact)")
    ax.axhline(2 * (sc.robot.D + sc.robot.d), color="grey", lw=0.8, ls=":", label="2(D + d)")
    ax.set(title=name, xlabel="t [s]")
axes[0].set_ylabel("distance [m]")
axes[0].legend()
fig.savefig("tutorial-distances.png", dpi=80)

# %% [markdown]
# `Run.plot` draws the paper's figures (trajectories, distances) as
# matplotlib handles:

# %%
fig, ax = runs["proposed+filter"].plot("trajectories")
fig.savefig("tutorial-trajectories.png", dpi=80)

# %% [markdown]
# ## A sweep of 50 random starts
#
# A sweep spec names the base scenario, the trials, a seed, the supervisors
# and what is drawn per trial. The built-in `paper-10k` (the evaluation's)
# draws the followers' starts in an annulus of 10-40 m around the reference,
# any heading, with the library's default gains; here its first 50 trials
# under the two supervisors. `run_sweep` writes its folder (the chunks,
# `results.parquet`, `sweep.json`) and returns one row per trial and
# supervisor.

# %%
spec = replace(fm.load_sweep_spec("paper-10k"), trials=50, supervisors=("proposed", "proposed+filter"))
df = run_sweep(spec, "tutorial-sweep")
print(df.groupby("supervisor")[["contact", "reached", "min_distance"]].mean())

# %% [markdown]
# The same from the command line: `formation sweep paper-10k --trials 50
# --supervisors proposed,proposed+filter --out tutorial-sweep-cli`, then
# `formation report tutorial-sweep-cli` (tables and figures) and
# `formation view tutorial-sweep-cli` (a page to explore the trials in a
# browser).
