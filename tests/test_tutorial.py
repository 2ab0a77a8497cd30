"""The tutorial notebook (``docs/tutorial.py``, jupytext percent format) runs from start to end.

It is executed as a user runs it, ``python tutorial.py`` in an empty folder
(``MPLBACKEND=Agg``), and what it leaves there is read back: its figures as
images, its sweep with the library's reader of results.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.py"


def test_tutorial_runs_and_leaves_its_figures_and_sweep(tmp_path: Path):
    pytest.importorskip("pyarrow", reason="the tutorial's sweep writes Parquet: formation-control[parquet]")
    import matplotlib.image as mpimg
    import pandas as pd

    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(TUTORIAL)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "tutorial-distances.png", "tutorial-sweep", "tutorial-trajectories.png"]
    for name in ("tutorial-distances.png", "tutorial-trajectories.png"):
        image = mpimg.imread(tmp_path / name)
        assert image.ndim == 3 and image.shape[0] > 100 and np.ptp(image) > 0  # drawn, not blank
    rows = pd.read_parquet(tmp_path / "tutorial-sweep" / "results.parquet")
    counts = rows.groupby("supervisor")["trial"].nunique().to_dict()
    assert counts == {"proposed": 50, "proposed+filter": 50}
    # what the docs state of the filter: no contact on the paper's random starts
    assert not rows.loc[rows["supervisor"] == "proposed+filter", "contact"].any()
    assert "proposed+filter" in proc.stdout


def test_tutorial_is_a_paired_notebook():
    jupytext = pytest.importorskip("jupytext", reason="pairing needs jupytext: pip install 'formation-control[docs]'")
    notebook = jupytext.read(TUTORIAL)
    kinds = [c.cell_type for c in notebook.cells]
    assert kinds[0] == "markdown" and kinds.count("code") >= 4 and kinds.count("markdown") >= 4
    assert "py:percent" in notebook.metadata["jupytext"]["formats"]
    assert "ipynb" in notebook.metadata["jupytext"]["formats"]
    # the notebook and the script are the same program: a round trip keeps every code cell
    again = jupytext.reads(jupytext.writes(notebook, fmt="py:percent"), fmt="py:percent")
    assert [c.source for c in again.cells if c.cell_type == "code"] == [
        c.source for c in notebook.cells if c.cell_type == "code"]
