"""``formation export RUN --format mcap``: the ROS 2 bag, read back with mcap's reader and the ROS 2 decoder.

The expected values come from the run folder's own files (``trajectory.csv``,
``events.csv`` read with pandas, times parsed as exact decimals), never from
the exporter; the messages are decoded by ``mcap-ros2-support`` from the
definitions stored in the file, and re-encoded by it to the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import formation as fm
from _main import run_main
from formation.io import OutputError, write_run
from formation.io.mcap_export import ros_names, stamps_ns

mcap_reader = pytest.importorskip("mcap.reader")
ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
ros2_writer = pytest.importorskip("mcap_ros2.writer")

ROBOTS = ("R", "F1", "F2")
TYPES = {"odom": "nav_msgs/msg/Odometry", "cmd_vel": "geometry_msgs/msg/Twist", "mode": "std_msgs/msg/String",
         "/tf": "tf2_msgs/msg/TFMessage", "/markers": "visualization_msgs/msg/MarkerArray",
         "/events": "std_msgs/msg/String", "/clock": "rosgraph_msgs/msg/Clock"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A 6 s paper run (a collision and two switches of F2 at 4.62 s and 5.86 s) saved as `formation run` does."""
    run = fm.simulate(fm.load_scenario("paper"), "proposed", duration=6.0)
    return write_run(run, tmp_path_factory.mktemp("runs") / "paper", figures=False)


@pytest.fixture(scope="module")
def bag(folder) -> Path:
    return fm.export_mcap(folder, folder / "run.mcap")


@pytest.fixture(scope="module")
def csv(folder) -> pd.DataFrame:
    """trajectory.csv, with each time as exact nanoseconds of its decimal text."""
    df = pd.read_csv(folder / "trajectory.csv", dtype={"t": str, "robot": str, "mode": str}, keep_default_na=False)
    df["ns"] = [int(Decimal(t) * 10**9) for t in df["t"]]
    return df


def read(path: Path) -> list[tuple[str, str, int, int, bytes, object]]:
    """``(topic, schema name, log time, publish time, raw data, decoded)`` of every message, in file order."""
    out = []
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            out.append((channel.topic, schema.name, message.log_time, message.publish_time, message.data, decoded))
    return out


@pytest.fixture(scope="module")
def messages(bag):
    return read(bag)


def on(messages, topic: str) -> list:
    return [m for m in messages if m[0] == topic]


def stamp_ns(stamp) -> int:
    assert 0 <= stamp.nanosec < 10**9
    return stamp.sec * 10**9 + stamp.nanosec


def yaw(q) -> float:
    return 2 * math.atan2(q.z, q.w)


def wrapped(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def test_topics_schemas_and_counts(messages, csv, folder):
    S = csv["t"].nunique()
    events = pd.read_csv(folder / "events.csv")
    topics = {m[0]: m[1] for m in messages}
    expected = {f"/{r}/{k}": TYPES[k] for r in ROBOTS for k in ("odom", "cmd_vel", "mode")}
    expected |= {t: TYPES[t] for t in ("/tf", "/markers", "/events", "/clock")}
    assert topics == expected
    for r in ROBOTS:
        assert len(on(messages, f"/{r}/odom")) == len(on(messages, f"/{r}/cmd_vel")) == S
        modes = csv[csv["robot"] == r]["mode"].to_numpy()
        assert len(on(messages, f"/{r}/mode")) == 1 + int((modes[1:] != modes[:-1]).sum())
    assert len(on(messages, "/tf")) == len(on(messages, "/clock")) == S
    assert len(on(messages, "/events")) == len(events) > 0
    assert 1 <= len(on(messages, "/markers")) < S


def test_stamps_are_the_exact_sample_times_and_monotone(messages, csv):
    grid = sorted(set(csv["ns"]))
    assert [m[2] for m in messages] == sorted(m[2] for m in messages)  # log time never goes back
    assert all(m[2] == m[3] for m in messages)
    clocks = on(messages, "/clock")
    assert [stamp_ns(m[5].clock) for m in clocks] == [m[2] for m in clocks] == grid
    assert any(n % 10**9 for n in grid)  # nanoseconds carry something
    for r in ROBOTS:
        odom = on(messages, f"/{r}/odom")
        assert [stamp_ns(m[5].header.stamp) for m in odom] == [m[2] for m in odom] == grid
        assert [m[2] for m in on(messages, f"/{r}/cmd_vel")] == grid
    for m in on(messages, "/tf"):
        assert {stamp_ns(tr.header.stamp) for tr in m[5].transforms} == {m[2]}


def test_odometry_and_cmd_vel_are_the_trajectory(messages, csv):
    for r in ROBOTS:
        rows = csv[csv["robot"] == r]
        odom = [m[5] for m in on(messages, f"/{r}/odom")]
        assert {o.header.frame_id for o in odom} == {"map"}
        assert {o.child_frame_id for o in odom} == {f"{r}/base_link"}
        pose = np.array([[o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z] for o in odom])
        assert np.allclose(pose[:, :2], rows[["x", "y"]].to_numpy(), rtol=1e-12, atol=1e-12)
        assert not pose[:, 2].any()
        q = [o.pose.pose.orientation for o in odom]
        assert not np.any([[p.x, p.y] for p in q])
        assert np.allclose([math.hypot(p.x, p.y, p.z, p.w) for p in q], 1.0, atol=1e-12)
        assert np.allclose(wrapped([yaw(p) for p in q] - rows["theta"].to_numpy()), 0, atol=1e-9)
        twist = np.array([[o.twist.twist.linear.x, o.twist.twist.angular.z] for o in odom])
        assert np.allclose(twist, rows[["v", "omega"]].to_numpy(), rtol=1e-12, atol=1e-12)
        rest = [(o.twist.twist.linear.y, o.twist.twist.linear.z, o.twist.twist.angular.x, o.twist.twist.angular.y)
                for o in odom]
        assert not np.any(rest)
        cmd = np.array([[m[5].linear.x, m[5].angular.z] for m in on(messages, f"/{r}/cmd_vel")])
        assert np.allclose(cmd, rows[["v", "omega"]].to_numpy(), rtol=1e-12, atol=1e-12)
    theta = csv[csv["robot"] == "F2"]["theta"].to_numpy()
    assert np.ptp(theta) > 0.5 and (np.abs(wrapped(theta)) > 0.3).any()  # the yaw test can tell a sign


def test_tf_is_map_to_each_base_link_at_the_odometry_pose(messages):
    odom = {r: [m[5].pose.pose for m in on(messages, f"/{r}/odom")] for r in ROBOTS}
    for s, m in enumerate(on(messages, "/tf")):
        transforms = m[5].transforms
        assert [(tr.header.frame_id, tr.child_frame_id) for tr in transforms] == [
            ("map", f"{r}/base_link") for r in ROBOTS]
        for tr, r in zip(transforms, ROBOTS, strict=True):
            p, t = odom[r][s], tr.transform
            assert (t.translation.x, t.translation.y, t.translation.z) == (p.position.x, p.position.y, 0.0)
            assert (t.rotation.z, t.rotation.w) == (p.orientation.z, p.orientation.w)


def test_modes_and_events(messages, csv, folder):
    for r in ROBOTS:
        rows = csv[csv["robot"] == r]
        modes = rows["mode"].to_numpy()
        changed = np.r_[True, modes[1:] != modes[:-1]]
        got = on(messages, f"/{r}/mode")
        assert [m[5].data for m in got] == list(modes[changed])
        assert [m[2] for m in got] == list(rows["ns"].to_numpy()[changed])
    events = pd.read_csv(folder / "events.csv", dtype=str, keep_default_na=False)
    got = on(messages, "/events")
    payload = [json.loads(m[5].data) for m in got]
    assert [m[2] for m in got] == [int(Decimal(t) * 10**9) for t in events["t"]]
    assert [(p["robot"], p["event"], p["other"]) for p in payload] == list(
        zip(events["robot"], events["event"], events["other"], strict=True))
    assert [p["t"] for p in payload] == [float(t) for t in events["t"]]
    assert [p["case"] for p in payload] == [int(c) if c else None for c in events["case"]]
    assert [p["leader1"] for p in payload] == [c or None for c in events["leader1"]]
    assert np.allclose([p["x"] for p in payload], events["x"].astype(float), rtol=1e-12)


def test_markers_follow_each_robot_with_its_mode_colour(messages, folder):
    summary = json.loads((folder / "summary.json").read_text())
    D, d = summary["robot"]["D"], summary["robot"]["d"]
    first = on(messages, "/markers")[0]
    assert first[2] == 0
    markers = first[5].markers
    assert {(m.header.frame_id, m.ns) for m in markers} == {(f"{r}/base_link", r) for r in ROBOTS}
    assert all(m.frame_locked and m.action == 0 for m in markers)
    bodies = {m.ns: m for m in markers if m.id == 0}
    assert all(b.type == 3 and math.isclose(b.scale.x, 2 * D) for b in bodies.values())  # CYLINDER, diameter 2D
    circles = [m for m in markers if m.id == 2]
    assert len(circles) == 3 and all(math.isclose(c.scale.x, 2 * (D + d)) for c in circles)
    assert {m.type for m in markers} == {0, 3, 9} and {m.text for m in markers if m.type == 9} == set(ROBOTS)
    ref, vr = (fm.get_supervisor("proposed").modes[k].color for k in (0, 1))
    for name, color in (("R", ref), ("F1", vr)):
        c = bodies[name].color
        assert [round(x * 255) for x in (c.r, c.g, c.b)] == [int(color[k: k + 2], 16) for k in (1, 3, 5)]


@pytest.fixture(scope="module")
def schemas(bag) -> dict[str, str]:
    """The schema texts stored in the file, by name."""
    with bag.open("rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    return {s.name: s.data.decode() for s in summary.schemas.values()}


def test_the_ros2_encoder_writes_the_same_bytes(messages, schemas, tmp_path):
    """Each first message, decoded and encoded again by mcap-ros2-support, is byte for byte what was written."""
    firsts: dict[str, tuple] = {}
    for m in messages:
        firsts.setdefault(m[0], m)
    again = tmp_path / "again.mcap"
    with again.open("wb") as f:
        writer = ros2_writer.Writer(f)
        for topic, (_, name, ns, _, _, decoded) in firsts.items():
            writer.write_message(topic, writer.register_msgdef(name, schemas[name]), decoded, log_time=ns)
        writer.finish()
    assert {m[0]: m[4] for m in read(again)} == {t: m[4] for t, m in firsts.items()}


def test_summary_has_the_statistics_ros2_bag_reads(bag, messages):
    """rosbag2 takes the message counts, start and duration of a bag from the MCAP summary's statistics."""
    with bag.open("rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    stats = summary.statistics
    assert stats.message_count == len(messages)
    assert (stats.message_start_time, stats.message_end_time) == (0, max(m[2] for m in messages))
    counts = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
    assert counts == {t: len(on(messages, t)) for t in {m[0] for m in messages}}


def test_schemas_carry_their_dependencies(schemas):
    odom = schemas["nav_msgs/msg/Odometry"]
    assert odom.startswith("# This represents an estimate of a position and velocity in free space.")
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"):
        assert odom.count(f"\n{'=' * 80}\nMSG: {dep}\n") == 1
    assert "MSG: sensor_msgs/CompressedImage" in schemas["visualization_msgs/msg/MarkerArray"]


def test_topics_frame_and_a_run_object(folder, tmp_path, csv):
    run = fm.io.read_run(folder)
    out = fm.export_mcap(run, tmp_path / "sub" / "odom.mcap", topics=["odom", "tf"], frame="world")
    got = read(out)
    assert {m[0] for m in got} == {"/tf", *(f"/{r}/odom" for r in ROBOTS)}
    assert {m[5].header.frame_id for m in got if m[0].endswith("odom")} == {"world"}
    with pytest.raises(ValueError, match="topics: expected some of"):
        fm.export_mcap(run, tmp_path / "x.mcap", topics=["odom", "lidar"])
    with pytest.raises(ValueError, match="frame: expected a ROS frame name"):
        fm.export_mcap(run, tmp_path / "x.mcap", frame="/map")
    for args, kwargs, says in (((None, tmp_path / "x.mcap"), {}, "export_mcap: run: expected a formation.Run"),
                               ((run, 3), {}, "export_mcap: path: expected a file path"),
                               ((run, tmp_path / "x.mcap"), {"topics": 3}, "export_mcap: topics: expected names"),
                               ((run, tmp_path / "x.mcap"), {"frame": None}, "export_mcap: frame: expected a frame")):
        with pytest.raises(TypeError, match="^" + says):
            fm.export_mcap(*args, **kwargs)
    assert not (tmp_path / "x.mcap").exists()


def test_sparse_samples_keep_every_message_in_time_order(tmp_path):
    """Saved every 7th step: events fall between samples, at their own times; the last sample is 6 s."""
    paper = fm.load_scenario("paper")
    sc = dataclasses.replace(paper, sim=paper.sim.replace(duration=6.0, save_every=7))
    folder = write_run(fm.simulate(sc), tmp_path / "sparse", figures=False)
    got = read(fm.export_mcap(folder, tmp_path / "sparse.mcap"))
    assert [m[2] for m in got] == sorted(m[2] for m in got)
    csv = pd.read_csv(folder / "trajectory.csv", dtype={"t": str})
    grid = sorted({int(Decimal(t) * 10**9) for t in csv["t"]})
    assert grid[-1] == 6 * 10**9 and grid[-2] == 5_950_000_000
    assert [m[2] for m in on(got, "/clock")] == [stamp_ns(m[5].clock) for m in on(got, "/clock")] == grid
    events = pd.read_csv(folder / "events.csv", dtype=str)
    at = [m[2] for m in on(got, "/events")]
    assert at == [int(Decimal(t) * 10**9) for t in events["t"]] and not set(at) <= set(grid)


def test_names_and_times_for_ros():
    names = ros_names(["R", "robot 1", "robot_1", "1st", "a--b", ""])
    assert names == ("R", "robot_1", "robot_1_2", "r1st", "a_b", "r")
    assert stamps_ns([0.0, 0.29, 1.000000001, 2.5]).tolist() == [0, 290_000_000, 1_000_000_001, 2_500_000_000]
    for bad in ([-0.01, 0.0], [0.0, math.nan], [1.0, 0.5], [2.0**31]):
        with pytest.raises(ValueError, match="times: expected"):
            stamps_ns(bad)


def test_never_replaces_a_users_file_and_keeps_the_previous_on_failure(folder, tmp_path, monkeypatch):
    mine = tmp_path / "mine.mcap"
    mine.write_bytes(b"my data")
    with pytest.raises(OutputError, match="formation did not write it"):
        fm.export_mcap(folder, mine)
    assert mine.read_bytes() == b"my data"
    ours = folder / "again.mcap"
    fm.export_mcap(folder, ours, topics=["clock"])
    fm.export_mcap(folder, ours, topics=["clock", "tf"])  # its own file (the run marker lists it) is replaced
    before = ours.read_bytes()
    from formation.io import cdr

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cdr, "tf_message", broken)
    with pytest.raises(OSError, match="No space"):
        fm.export_mcap(folder, ours)
    assert ours.read_bytes() == before
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp.mcap")]


def test_cli_exit_codes(folder, tmp_path, capsys, monkeypatch):
    out = tmp_path / "cli.mcap"
    code, stdout, err = run_main(["export", str(folder), "--format", "mcap", "--out", str(out)], capsys)
    assert (code, stdout.strip(), err) == (0, str(out), "")
    assert {m[0] for m in read(out)} >= {"/clock", "/tf", "/R/odom"}
    user = tmp_path / "user.mcap"
    user.write_bytes(b"x")
    (tmp_path / "folder.mcap").mkdir()
    cases = [
        (["export", str(tmp_path / "nothing")], "not a folder of a saved run"),
        (["export", str(tmp_path)], "missing trajectory.csv"),
        (["export", str(folder), "--format", "rosbag"], "--format: expected one of mcap, got 'rosbag'"),
        (["export", str(folder), "--out", str(tmp_path / "x.db3")], "expected a .mcap file"),
        (["export", str(folder), "--out", str(tmp_path / "folder.mcap")], "is a folder or a symbolic link"),
        (["export", str(folder), "--out", str(user)], "exists and formation did not write it"),
        (["export", str(folder), "--topics", "odom,scan"], "--topics: expected some of"),
        (["export", str(folder), "--frame", "a b"], "--frame: expected a ROS frame name"),
    ]
    for argv, fragment in cases:
        code, stdout, err = run_main(argv, capsys)
        assert code == 2 and err.startswith("formation: ") and fragment in err and err.count("\n") == 1, (argv, err)
    assert user.read_bytes() == b"x"
    monkeypatch.setitem(sys.modules, "mcap.writer", None)  # as if mcap were not installed
    code, _, err = run_main(["export", str(folder), "--out", str(tmp_path / "y.mcap")], capsys)
    assert code == 2 and "pip install 'formation-control[ros]'" in err and err.count("\n") == 1
    assert not (tmp_path / "y.mcap").exists()


def test_a_damaged_run_is_one_line(folder, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in ("trajectory.csv", "events.csv", "summary.json"):
        (bad / f).write_bytes((folder / f).read_bytes())
    text = (bad / "trajectory.csv").read_text().splitlines()
    text[1] = "-1" + text[1][text[1].index(","):]  # a time before 0
    (bad / "trajectory.csv").write_text("\n".join(text) + "\n")
    code, _, err = run_main(["export", str(bad)], capsys)
    assert code == 2 and "cannot read the saved run" in err and err.count("\n") == 1
    assert not (bad / "run.mcap").exists()


def test_the_obstacles_are_markers_in_the_world_frame(tmp_path):
    """The built-in obstacles: a cylinder per circle where it is (the walker moves), a thin box per wall and per
    polygon edge, from end to end, in namespace obstacles of the world frame; none without obstacles."""
    sc = fm.load_scenario("obstacles").with_options(duration=2.0)
    folder = write_run(fm.simulate(sc, "vr-only"), tmp_path / "run", figures=False)
    bag = fm.export_mcap(folder, tmp_path / "o.mcap")
    arrays = on(read(bag), "/markers")
    obs = sc.obstacle_set()
    assert obs is not None
    seg, _ = obs.segments()
    for _, _, stamp, _, _, msg in (arrays[0], arrays[-1]):
        mine = [m for m in msg.markers if m.ns == "obstacles"]
        assert all(m.header.frame_id == "map" and not m.frame_locked for m in mine)
        cyl = sorted((m for m in mine if m.type == 3), key=lambda m: m.id)
        centres = obs.centres(stamp / 1e9)
        assert len(cyl) == len(obs.circles)
        for m, c, r in zip(cyl, centres, obs.circles[:, 2], strict=True):
            assert math.isclose(m.pose.position.x, c[0]) and math.isclose(m.pose.position.y, c[1])
            assert math.isclose(m.scale.x, 2 * r)
        boxes = [m for m in mine if m.type == 1]
        assert len(boxes) == len(seg) and len({m.id for m in mine}) == len(mine)
        for m in boxes:  # each box spans one segment: its centre is a segment's midpoint, its length the segment's
            mid = (seg[:, :2] + seg[:, 2:]) / 2
            k = int(np.argmin(np.hypot(mid[:, 0] - m.pose.position.x, mid[:, 1] - m.pose.position.y)))
            assert math.isclose(m.scale.x, float(np.hypot(*(seg[k, 2:] - seg[k, :2]))), rel_tol=1e-12)
    assert arrays[0][5].markers != arrays[-1][5].markers  # the walker moved
