"""Animations: GIF (Pillow) and MP4 (imageio-ffmpeg), frame sampling, status text."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from PIL import Image

import formation as fm
from formation.animate import MAX_FRAMES, animate, frame_indices, status_lines
from formation.io import as_run
from test_plot import synthetic_run


@pytest.fixture(scope="module")
def short_run() -> fm.Result:
    return fm.simulate(fm.load_scenario("paper"), "proposed", duration=2.0)


def gif_frames(path) -> int:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return im.n_frames


def test_gif_has_frames(short_run, tmp_path):
    out = animate(short_run, tmp_path / "a.gif", fps=10, progress=False)
    assert out == tmp_path / "a.gif" and out.stat().st_size > 0
    # 2 s in real time at 10 fps: 21 frames.
    assert gif_frames(out) == len(frame_indices(short_run.t, 10)) == 21
    with Image.open(out) as im:
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        assert (first[2, 2] == 255).all()  # white background kept exactly
        im.seek(im.n_frames - 1)
        assert not np.array_equal(first, np.asarray(im.convert("RGB")))


def test_max_frames_and_duration(short_run, tmp_path):
    assert gif_frames(animate(short_run, tmp_path / "m.gif", max_frames=7, progress=False)) == 7
    out = animate(short_run, tmp_path / "d.gif", fps=10, duration=0.5, progress=False)
    assert gif_frames(out) == 6


def test_progress_bar_and_callback(short_run, tmp_path, capsys):
    calls = []
    animate(short_run, tmp_path / "p.gif", max_frames=5, progress=True,
            progress_callback=lambda i, n: calls.append((i, n)))
    assert calls == [(i, 5) for i in range(5)]
    assert "rendering p.gif" in capsys.readouterr().out


def test_without_robot_params(tmp_path):
    run = synthetic_run(with_params=False)
    assert gif_frames(animate(run, tmp_path / "s.gif", max_frames=4, progress=False)) == 4


def test_mp4(short_run, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = animate(short_run, tmp_path / "a.mp4", fps=10, max_frames=12, progress=False)
    data = out.read_bytes()
    assert len(data) > 1000 and data[4:8] == b"ftyp"
    nframes, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert nframes == 12


def test_mp4_without_ffmpeg(short_run, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import now fails
    with pytest.raises(ValueError, match=r"pip install 'formation-control\[video\]'"):
        animate(short_run, tmp_path / "a.mp4", progress=False)
    assert not (tmp_path / "a.mp4").exists()


def test_bad_suffix(short_run, tmp_path):
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        animate(short_run, tmp_path / "a.avi", progress=False)


def test_frame_indices():
    t = np.arange(4001) * 0.01  # a 40 s run
    idx = frame_indices(t, 20)
    assert len(idx) == MAX_FRAMES == 800
    assert idx[0] == 0 and idx[-1] == 4000 and (np.diff(idx) > 0).all()
    assert len(frame_indices(t, 20, max_frames=100)) == 100
    assert len(frame_indices(t, 10, duration=2.0)) == 21
    assert len(frame_indices(t[:5], 20)) == 2  # 0.04 s -> start and end
    assert len(frame_indices(t[:1], 20)) == 1
    with pytest.raises(ValueError):
        frame_indices(t, 0)


def test_status_lines():
    run = synthetic_run()
    k = int(np.searchsorted(run.t, 3.0))
    assert status_lines(run, k) == ["F1  VR tracking", "F2  l-l case 3", "    leaders F1, Px-F2"]
    k = int(np.searchsorted(run.t, 7.0))
    assert status_lines(run, k)[-1] == "    leaders F1, VRR-F2"
    assert status_lines(run, 0) == ["F1  VR tracking", "F2  VR tracking"]


def test_accepts_folder_path(tmp_path):
    from test_plot import write_folder

    res = fm.simulate(fm.load_scenario("paper"), "proposed", duration=0.5)
    folder = write_folder(res, tmp_path / "run")
    out = animate(folder, tmp_path / "f.gif", max_frames=3, progress=False)
    assert gif_frames(out) == 3
    assert isinstance(as_run(folder), fm.Run)
