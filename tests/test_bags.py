"""ROS bags -> raw ``teleop_real`` episodes -> one LeRobotDataset with simulated episodes.

The bags are written here with rosbags' own writers (ROS 1, ROS 2 sqlite3 and mcap), a few seconds at
realistic rates with jittered stamps and receipt latencies. Each image's red channel encodes its message
index, each command and odometry message its time, so the test can tell which message every tick got and
check it against the nearest / hold-last rules computed here by brute force.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import StubController

pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_typestore  # noqa: E402

from lerobot_rowturn.cli import main  # noqa: E402
from lerobot_rowturn.constants import (  # noqa: E402
    LIDAR_GRID_X,
    LIDAR_GRID_Y,
    LIDAR_RANGE,
    LIDAR_SECTORS,
    STATE_FEATURES,
)
from lerobot_rowturn.data.bags import BagError, BagMapping, import_bags  # noqa: E402
from lerobot_rowturn.data.episodes import UNKNOWN_FIELDS, UNKNOWN_INT, list_episodes, read_episode  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
TS = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000 * 10**9
"""The bags' clock starts at a realistic epoch time (ns)."""
H, W = 48, 64
CAMERA_HZ, COMMAND_HZ, ODOMETRY_HZ, IMU_HZ = 15, 20, 50, 100
TOPICS = {
    "front": "/cam/front",
    "left": "/cam/left",
    "right": "/cam/right",
    "command": "/cmd_vel",
    "odometry": "/odom",
    "imu": "/imu",
}
MARKER = "/record"
LIDAR, LIDAR_HZ, LIDAR_BEAMS = "/scan", 40, 1080
"""A UST-10LX-like scan: 0.25 deg beams over 270 deg (half a beam off the sector edges), 40 Hz."""


def _mapping(**changes) -> BagMapping:
    doc = {
        "task": {"direction": "left", "rows_to_skip": 1},
        "topics": dict(TOPICS),
        "episodes": {"marker": MARKER},
        "resample": {"image_size": [H, W], "max_gap_s": 0.15},
        "state": {"features": ["velocity", "heading", "displacement"]},
    }
    for key, value in changes.items():
        table, name = key.split("__")
        if value is None:
            doc[table].pop(name, None)
        else:
            doc[table][name] = value
    return BagMapping.from_dict(doc, "test mapping")


@dataclass
class Log:
    """What a bag holds, by topic: header stamps, receipt times (ns) and the values written."""

    stamps: dict[str, list[int]] = field(default_factory=dict)
    receipts: dict[str, list[int]] = field(default_factory=dict)
    values: dict[str, list] = field(default_factory=dict)

    def add(self, topic: str, stamp: int, receipt: int, value) -> None:
        self.stamps.setdefault(topic, []).append(stamp)
        self.receipts.setdefault(topic, []).append(receipt)
        self.values.setdefault(topic, []).append(value)


def _time(ns: int):
    return TS.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int):
    return TS.types["std_msgs/msg/Header"](stamp=_time(ns), frame_id="base_link")


def _quaternion(yaw: float):
    return TS.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _vector(x: float = 0.0, z: float = 0.0):
    return TS.types["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=z)


def _twist(v: float, omega: float):
    return TS.types["geometry_msgs/msg/Twist"](linear=_vector(x=v), angular=_vector(z=omega))


def _image(index: int, cam: int, stamp: int, compressed: bool):
    rgb = np.empty((60, 80, 3), np.uint8)  # resized to 48x64 by the importer
    rgb[...] = (4 * index, 60 + 60 * cam, 128)
    if compressed:
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok
        msg = TS.types["sensor_msgs/msg/CompressedImage"](
            header=_header(stamp), format="jpeg", data=jpg.ravel()
        )
        return msg, "sensor_msgs/msg/CompressedImage"
    msg = TS.types["sensor_msgs/msg/Image"](
        header=_header(stamp),
        height=60,
        width=80,
        encoding="rgb8",
        is_bigendian=0,
        step=240,
        data=rgb.ravel(),
    )
    return msg, "sensor_msgs/msg/Image"


def write_bag(
    path: Path,
    storage: str = "ros1",
    *,
    compressed: bool = False,
    stamped_command: bool = True,
    duration: float = 4.0,
    markers: tuple[tuple[float, bool], ...] = ((0.4, True), (2.0, False), (2.3, True), (3.7, False)),
    camera_gap: tuple[float, float] | None = None,
    late: tuple[str, int] = ("/cam/left", 10),
    skip: tuple[str, ...] = (),
    command_type: str | None = None,
    lidar: bool = False,
    seed: int = 0,
) -> Log:
    """A bag of ``duration`` s: three cameras, the command, odometry, IMU and the episode marker.
    ``camera_gap`` (s, s): the front camera sends nothing then; ``late``: one message received 0.4 s
    after its stamp; ``command_type``: write the command topic as another type; ``lidar``: also a
    ``LaserScan`` topic whose ranges grow with the message index (with invalid beams among them)."""
    rng = np.random.default_rng(seed)
    log, messages = Log(), []

    def emit(
        topic: str, hz: float, make, stamped: bool = True, gap: tuple[float, float] | None = None
    ) -> None:
        for i in range(int(duration * hz)):
            stamp = T0 + int(i * 1e9 / hz) + int(rng.uniform(-4e6, 4e6))
            receipt = stamp + int(rng.uniform(1e6, 20e6))
            if gap and gap[0] <= (stamp - T0) / 1e9 < gap[1]:
                continue
            if (topic, i) == late:
                receipt = stamp + int(0.4e9)
            msg, msgtype, value = make(i, stamp)
            log.add(topic, stamp if stamped else receipt, receipt, value)
            messages.append((receipt, topic, msgtype, msg))

    for c, cam in enumerate(("front", "left", "right")):
        if TOPICS[cam] in skip:
            continue

        def camera(i, stamp, c=c):
            return (*_image(i, c, stamp, compressed), i)

        emit(TOPICS[cam], CAMERA_HZ, camera, gap=camera_gap if cam == "front" else None)

    def command(i, stamp):
        v, omega = 0.3 + 0.001 * i, -0.2 + 0.002 * i
        if command_type == "std_msgs/msg/Bool":
            return TS.types["std_msgs/msg/Bool"](data=True), command_type, (v, omega)
        if stamped_command:
            msg = TS.types["geometry_msgs/msg/TwistStamped"](header=_header(stamp), twist=_twist(v, omega))
            return msg, "geometry_msgs/msg/TwistStamped", (v, omega)
        return _twist(v, omega), "geometry_msgs/msg/Twist", (v, omega)

    if TOPICS["command"] not in skip:
        emit(TOPICS["command"], COMMAND_HZ, command, stamped=stamped_command and command_type is None)

    def odometry(i, stamp):
        t = (stamp - T0) / 1e9
        x, y, yaw = 1.0 + 0.5 * t, 2.0 + 0.1 * t, 0.3
        pose = TS.types["geometry_msgs/msg/Pose"](
            position=TS.types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=_quaternion(yaw)
        )
        cov = np.zeros(36)
        msg = TS.types["nav_msgs/msg/Odometry"](
            header=_header(stamp),
            child_frame_id="base_link",
            pose=TS.types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=TS.types["geometry_msgs/msg/TwistWithCovariance"](
                twist=_twist(0.5 + t / 100, 0.1 * t), covariance=cov
            ),
        )
        return msg, "nav_msgs/msg/Odometry", (0.5 + t / 100, 0.1 * t, x, y, yaw)

    emit(TOPICS["odometry"], ODOMETRY_HZ, odometry)

    def imu(i, stamp):
        yaw = 3.0 + 0.15 * (stamp - T0) / 1e9  # crosses +pi: the heading must be unwrapped
        msg = TS.types["sensor_msgs/msg/Imu"](
            header=_header(stamp),
            orientation=_quaternion(yaw),
            orientation_covariance=np.zeros(9),
            angular_velocity=_vector(z=0.15),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=_vector(),
            linear_acceleration_covariance=np.zeros(9),
        )
        return msg, "sensor_msgs/msg/Imu", yaw

    emit(TOPICS["imu"], IMU_HZ, imu)

    def scan(i, stamp):
        angles = np.deg2rad(np.linspace(-135 + 0.125, 135 - 0.125, LIDAR_BEAMS))
        ranges = 0.5 + 0.02 * i + 0.3 * np.abs(np.sin(3 * angles)) + 0.001 * np.arange(LIDAR_BEAMS)
        ranges[::7] = np.inf  # no return
        ranges[3::11] = 0.01  # below range_min
        ranges[np.abs(angles) < np.deg2rad(20)] = 30.0  # beyond range_max: nothing ahead
        msg = TS.types["sensor_msgs/msg/LaserScan"](
            header=_header(stamp),
            angle_min=float(angles[0]),
            angle_max=float(angles[-1]),
            angle_increment=float(angles[1] - angles[0]),
            time_increment=0.0,
            scan_time=1 / LIDAR_HZ,
            range_min=0.02,
            range_max=25.0,
            ranges=ranges.astype(np.float32),
            intensities=np.zeros(0, np.float32),
        )
        valid = np.isfinite(ranges) & (ranges >= 0.02) & (ranges <= 25.0)
        return msg, "sensor_msgs/msg/LaserScan", (angles, ranges.astype(np.float32), valid)

    if lidar:
        emit(LIDAR, LIDAR_HZ, scan)
    for t, on in markers:
        receipt = T0 + int(t * 1e9)
        log.add(MARKER, receipt, receipt, on)
        messages.append((receipt, MARKER, "std_msgs/msg/Bool", TS.types["std_msgs/msg/Bool"](data=on)))
    messages.sort(key=lambda m: m[0])
    _write(path, storage, messages)
    return log


def _write(path: Path, storage: str, messages: list) -> None:
    if storage == "ros1":
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), TS.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer(path, version=9, storage_plugin=plugin), TS.serialize_cdr
    with writer:
        connections = {}
        for receipt, topic, msgtype, msg in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(connections[topic], receipt, serialize(msg, msgtype))


def _expected(log: Log, start: float, stop: float, max_gap: float = 0.15) -> dict:
    """Brute force: the ticks kept, each topic's message index per kept tick (nearest, or hold-last for
    the command)."""
    ticks = [T0 + int(round(start * 1e9)) + k * 100_000_000 for k in range(int(round((stop - start) * 10)))]
    ticks = [t for t in ticks if t < T0 + int(round(stop * 1e9))]
    kept, picks = [], {k: [] for k in TOPICS}
    for tick in ticks:
        pick, ok = {}, True
        for key, topic in TOPICS.items():
            stamps = np.asarray(log.stamps[topic])
            if key == "command":
                before = np.flatnonzero(stamps <= tick)
                ok &= len(before) > 0
                pick[key] = before[np.argmax(stamps[before])] if len(before) else -1
            else:
                i = int(np.argmin(np.abs(stamps - tick)))
                ok &= abs(stamps[i] - tick) <= max_gap * 1e9
                pick[key] = i
        if ok:
            kept.append(tick)
            for key in TOPICS:
                picks[key].append(pick[key])
    return {"ticks": kept, "picks": picks}


def _check_episode(path: Path, log: Log, window: tuple[float, float], compressed: bool) -> None:
    ep = read_episode(path)
    exp = _expected(log, *window)
    assert ep.meta["source"] == "teleop_real" and ep.meta["unknown"] == list(UNKNOWN_FIELDS)
    assert ep.meta["outcome"]["success"] is None and ep.meta["seed"] is None
    assert ep.meta["state_names"] == ["v", "omega", "heading", "dx", "dy"]
    assert ep.num_frames == len(exp["ticks"])
    t = np.asarray(exp["ticks"])
    np.testing.assert_allclose(ep.steps["timestamp"], (t - t[0]) / 1e9, atol=1e-9)
    cmd = np.asarray(log.values[TOPICS["command"]])[exp["picks"]["command"]]
    np.testing.assert_allclose(ep.steps["action"], cmd, atol=1e-6)
    np.testing.assert_array_equal(ep.steps["command"], ep.steps["action"])
    odo = np.asarray(log.values[TOPICS["odometry"]])[exp["picks"]["odometry"]]
    state = ep.steps["state"]
    np.testing.assert_allclose(state[:, :2], odo[:, :2], atol=1e-6)
    imu = np.unwrap(np.asarray(log.values[TOPICS["imu"]])[exp["picks"]["imu"]])
    np.testing.assert_allclose(state[:, 2], imu - imu[0], atol=1e-5)  # unwrapped across +pi
    c, s = math.cos(0.3), math.sin(0.3)
    d = odo[:, 2:4] - odo[0, 2:4]
    np.testing.assert_allclose(state[:, 3], c * d[:, 0] + s * d[:, 1], atol=1e-5)
    np.testing.assert_allclose(state[:, 4], -s * d[:, 0] + c * d[:, 1], atol=1e-5)
    assert np.isnan(ep.steps["pose"]).all() and np.isnan(ep.steps["velocity"]).all()
    assert (ep.steps["phase"] == UNKNOWN_INT).all() and (ep.steps["lane"] == UNKNOWN_INT).all()
    assert not ep.steps["perturbed"].any()
    tolerance = 3 if compressed else 2
    for c_index, cam in enumerate(("front", "left", "right")):
        frames = ep.frames(cam).astype(int)
        assert frames.shape == (len(t), H, W, 3)
        red = frames[:, H // 2, W // 2, 0]
        np.testing.assert_allclose(red, 4 * np.asarray(exp["picks"][cam]), atol=tolerance)
        assert np.abs(frames[:, H // 2, W // 2, 1] - (60 + 60 * c_index)).max() <= tolerance


@pytest.mark.parametrize(
    "storage, compressed, stamped", [("ros1", False, True), ("sqlite3", True, False), ("mcap", True, True)]
)
def test_import_resamples_every_topic_by_timestamp(storage, compressed, stamped, tmp_path: Path) -> None:
    bag = tmp_path / ("run.bag" if storage == "ros1" else "run")
    log = write_bag(bag, storage, compressed=compressed, stamped_command=stamped)
    report = import_bags([bag], _mapping(), tmp_path / "raw", progress=False)
    paths = list_episodes(tmp_path / "raw")
    assert [p.name for p in paths] == ["teleop_real-run-000", "teleop_real-run-001"] == report.episodes
    for path, window in zip(paths, [(0.4, 2.0), (2.3, 3.7)], strict=True):
        _check_episode(path, log, window, compressed)
    assert report.late == {**dict.fromkeys(TOPICS.values(), 0), "/cam/left": 1}


def test_the_goal_and_its_offset_by_odometry(tmp_path: Path) -> None:
    bag = tmp_path / "run.bag"
    write_bag(bag, "ros1")
    features = ["velocity", "displacement", "goal", "goal_offset"]
    mapping = _mapping(
        task__direction="right", task__rows_to_skip=2, task__row_spacing=0.5, state__features=features
    )
    import_bags([bag], mapping, tmp_path / "raw", progress=False)
    ep = read_episode(list_episodes(tmp_path / "raw")[0])
    assert ep.meta["state_names"] == ["v", "omega", "dx", "dy", "turn_sign", "rows_to_skip", "goal_dy"]
    state = ep.steps["state"]
    assert (state[:, 4] == -1).all() and (state[:, 5] == 2).all()
    # the target lane is three lanes of 0.5 m to the right of the start lane, where odometry began
    np.testing.assert_allclose(state[:, 6], -1.5 - state[:, 3], atol=1e-6)
    assert state[0, 6] == pytest.approx(-1.5) and np.ptp(state[:, 3]) > 0.05


def test_dropped_ticks_leave_a_gap_in_time(tmp_path: Path) -> None:
    bag = tmp_path / "gap.bag"
    log = write_bag(bag, camera_gap=(1.0, 1.5))
    report = import_bags([bag], _mapping(), tmp_path / "raw", progress=False)
    ep = read_episode(list_episodes(tmp_path / "raw")[0])
    exp = _expected(log, 0.4, 2.0)
    assert ep.num_frames == len(exp["ticks"]) < 16
    assert report.dropped["/cam/front"] == 16 - ep.num_frames >= 2
    assert np.diff(ep.steps["timestamp"]).max() == pytest.approx(
        0.1 * (2 + report.dropped["/cam/front"] - 1), abs=1e-6
    )


def test_time_ranges_and_an_episode_open_at_the_end(tmp_path: Path) -> None:
    bag = tmp_path / "open.bag"
    write_bag(bag, markers=((0.5, True), (1.5, False), (3.0, True)))
    report = import_bags([bag], _mapping(), tmp_path / "marker", progress=False)
    assert report.open_at_end == 1 and len(report.episodes) == 2
    ranges = _mapping(episodes__marker=None, episodes__ranges=[[1.0, 2.0]])
    import_bags([bag], ranges, tmp_path / "ranges", progress=False)
    (ep,) = map(read_episode, list_episodes(tmp_path / "ranges"))
    assert ep.num_frames == 10 and ep.meta["bag_window_s"][0] == pytest.approx(1.0, abs=0.03)


BAD = {
    "missing topic": ({"skip": ("/cam/right",)}, "topic /cam/right: right topic is missing"),
    "unknown message type": (
        {"command_type": "std_msgs/msg/Bool"},
        "topic /cmd_vel: message type std_msgs/msg/Bool is not geometry_msgs/msg/Twist or",
    ),
    "no frames in a window": ({"camera_gap": (0.2, 2.2)}, "topic /cam/front, at 0.4"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_bags_name_bag_topic_and_time_and_leave_nothing(case: str, tmp_path: Path) -> None:
    changes, message = BAD[case]
    bag = tmp_path / "bad.bag"
    write_bag(bag, **changes)
    good = tmp_path / "good.bag"
    write_bag(good)
    with pytest.raises(BagError, match=f"bag {bag}, {message}"):
        import_bags([good, bag], _mapping(), tmp_path / "raw", progress=False)
    assert not list((tmp_path / "raw").iterdir())  # the good bag's episodes are rolled back too


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_truncated_bag(storage: str, tmp_path: Path) -> None:
    bag = tmp_path / ("cut.bag" if storage == "ros1" else "cut")
    write_bag(bag, storage)
    data = bag if storage == "ros1" else next(bag.glob("*.db3"))
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(BagError, match=f"bag {bag}.*truncated"):
        import_bags([bag], _mapping(), tmp_path / "raw", progress=False)
    assert not (tmp_path / "raw").exists() or not list((tmp_path / "raw").iterdir())


def test_mapping_errors_name_the_file_and_key(tmp_path: Path) -> None:
    assert BagMapping.load("terrasentia").cameras["front"].startswith("/terrasentia/")
    with pytest.raises(ValueError, match=r"\[topics\] has no 'odometry'"):
        _mapping(topics__odometry=None)
    with pytest.raises(ValueError, match="needs the imu topic"):
        _mapping(topics__imu=None)
    with pytest.raises(ValueError, match="either marker"):
        _mapping(episodes__ranges=[[0.0, 1.0]])
    bad = tmp_path / "bad.toml"
    bad.write_text("[topics\n")
    with pytest.raises(ValueError, match=f"mapping {bad}: not valid TOML"):
        BagMapping.load(bad)
    with pytest.raises(FileNotFoundError, match="shipped mappings: \\['terrasentia'\\]"):
        BagMapping.load("nope")


@pytest.mark.parametrize(
    "change, problem",
    [
        (
            {"task__rows_to_skp": 2},
            r"unknown key \[task\] rows_to_skp; \[task\] keys are "
            r"\['direction', 'rows_to_skip', 'row_spacing'\]",
        ),
        ({"resample__max_gapp_s": 0.3}, r"unknown key \[resample\] max_gapp_s"),
        ({"task__row_spacing": 0}, r"\[task\] row_spacing must be > 0 m, got 0"),
        ({"resample__fps": "10"}, r"\[resample\] fps must be an integer, got '10'"),
        ({"task__rows_to_skip": True}, r"\[task\] rows_to_skip must be an integer, got True"),
        ({"resample__max_gap_s": "0.1"}, r"\[resample\] max_gap_s must be a number, got '0.1'"),
        (
            {"resample__image_size": [0, 0]},
            r"\[resample\] image_size must be \[height, width\] within 16..1024",
        ),
        ({"resample__image_size": [96]}, r"\[resample\] image_size must be \[height, width\]"),
        ({"resample__image_size": ["96", 128]}, r"\[resample\] image_size must be \[height, width\]"),
        ({"episodes__marker": None, "episodes__ranges": [[0, "x"]]}, r"\[episodes\] ranges must be"),
        ({"state__features": "velocity"}, r"\[state\] features must be a list of strings, got 'velocity'"),
        ({"topics__front": 3}, r"\[topics\] front must be a string, got 3"),
        ({"resample__camera_hfov_deg": "wide"}, r"\[resample\] camera_hfov_deg must be a number"),
    ],
)
def test_a_mapping_is_checked_against_its_schema(change: dict, problem: str) -> None:
    with pytest.raises(ValueError, match=f"mapping test mapping: {problem}"):
        _mapping(**change)


def test_a_table_that_is_not_a_table_is_named() -> None:
    doc = {"topics": dict(TOPICS), "episodes": {"marker": MARKER}, "task": "left"}
    with pytest.raises(ValueError, match=r"mapping m: \[task\] must be a table"):
        BagMapping.from_dict(doc, "m")


def test_cli_then_convert_with_simulated_episodes(tmp_path: Path, capsys) -> None:
    """Real and simulated episodes in one LeRobotDataset: frames, actions and timing as written, the
    card lists the real source and claims no privileged labels for it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_rowturn.data.convert import convert
    from lerobot_rowturn.data.recording import run_episode
    from lerobot_rowturn.sim.env import CornRowTurnEnv

    env = CornRowTurnEnv(image_height=H, image_width=W)
    run_episode(env, StubController(0.5), seed=1, source="mpc", out_dir=tmp_path / "sim", max_steps=10)
    env.close()
    bag = tmp_path / "field.bag"
    write_bag(bag, compressed=True)
    mapping = tmp_path / "robot.toml"
    mapping.write_text(
        "[topics]\n"
        + "".join(f'{k} = "{v}"\n' for k, v in TOPICS.items())
        + f'[episodes]\nmarker = "{MARKER}"\n[resample]\nimage_size = [{H}, {W}]\n'
    )
    assert (
        main(
            [
                "import-bag",
                str(bag),
                "--mapping",
                str(mapping),
                "--out",
                str(tmp_path / "real"),
                "--no-progress",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary["episodes"] == 2 and summary["frames"] == 16 + 14
    real = [read_episode(p) for p in list_episodes(tmp_path / "real")]

    root = tmp_path / "ds"
    convert([tmp_path / "sim", tmp_path / "real"], "local/mixed", root, progress=False)
    ds = LeRobotDataset("local/mixed", root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 3 and ds.meta.total_frames == 10 + 30
    rows = [json.loads(line) for line in (root / "meta/rowturn_episodes.jsonl").read_text().splitlines()]
    assert [r["source"] for r in rows] == ["mpc", "teleop_real", "teleop_real"]
    assert rows[1]["unknown"] == list(UNKNOWN_FIELDS) and rows[1]["bag"] == str(bag)
    table = ds.hf_dataset.with_format("numpy")[:]
    for index, ep in zip((1, 2), real, strict=True):
        mine = np.asarray(table["episode_index"]) == index
        np.testing.assert_allclose(np.stack(table["action"][mine]), ep.steps["action"], atol=1e-6)
        np.testing.assert_allclose(
            np.asarray(table["info.time"][mine]).ravel(), ep.steps["timestamp"], atol=1e-5
        )
        np.testing.assert_allclose(np.stack(table["observation.state"][mine]), ep.steps["state"], atol=1e-6)
        assert np.isnan(np.stack(table["info.pose"][mine])).all()
        first = int(np.flatnonzero(mine)[0])
        frame = ds[first + 3]["observation.images.front"].numpy()  # (3, H, W) in [0, 1]
        raw = ep.frames("front")[3].astype(float) / 255
        assert np.abs(frame.transpose(1, 2, 0) - raw).mean() < 0.03
        assert ds[first + 3]["timestamp"].item() == pytest.approx(3 / 10)
    card = (root / "README.md").read_text()
    assert "| teleop_real | 2 | 2 | 30 | unknown |" in card
    assert "2 episodes driven by a person on a real robot" in card
    assert "`info.pose`" in card and "no privileged label is claimed" in card
    shutil.rmtree(root)


def test_a_laser_scan_becomes_the_simulated_lidars_sectors(tmp_path: Path) -> None:
    bag = tmp_path / "scan.bag"
    log = write_bag(bag, lidar=True)
    features = ["velocity", "lidar", "lidar_median", "lidar_grid"]
    mapping = _mapping(topics__lidar=LIDAR, state__features=features)
    import_bags([bag], mapping, tmp_path / "raw", progress=False)
    ep = read_episode(list_episodes(tmp_path / "raw")[0])
    exp = _expected(log, 0.4, 2.0)
    assert ep.meta["state_names"] == [
        *("v", "omega"),
        *(f"lidar{i}" for i in range(LIDAR_SECTORS)),
        *(f"lidar_median{i}" for i in range(LIDAR_SECTORS)),
        *(f"lidar_grid{i}" for i in range(len(STATE_FEATURES["lidar_grid"]))),
    ]
    assert ep.meta["topics"]["lidar"] == LIDAR and ep.num_frames == len(exp["ticks"])
    stamps = np.asarray(log.stamps[LIDAR])
    for k, tick in enumerate(exp["ticks"]):
        angles, ranges, valid = log.values[LIDAR][int(np.argmin(np.abs(stamps - tick)))]
        # By hand: each sector's nearest valid return, and its median return with an invalid beam
        # reading LIDAR_RANGE (as a simulated beam without a return does).
        nearest, median = np.full(LIDAR_SECTORS, LIDAR_RANGE), np.full(LIDAR_SECTORS, LIDAR_RANGE)
        for sector in range(LIDAR_SECTORS):
            lo, hi = np.deg2rad(-135 + 15 * sector), np.deg2rad(-120 + 15 * sector)
            inside = (angles >= lo) & (angles < hi)
            if (inside & valid).any():
                nearest[sector] = min(ranges[inside & valid].min(), LIDAR_RANGE)
                median[sector] = np.median(
                    np.where(valid, np.minimum(ranges, LIDAR_RANGE), LIDAR_RANGE)[inside]
                )
        # The grid: each valid return within the field of view weighs the scan's step in degrees (0.25).
        degrees = np.zeros((len(LIDAR_GRID_X) - 1, len(LIDAR_GRID_Y) - 1))
        for a, r in zip(angles[valid], ranges[valid], strict=True):
            x, y = r * np.cos(a), r * np.sin(a)
            ix = [i for i in range(degrees.shape[0]) if LIDAR_GRID_X[i] <= x < LIDAR_GRID_X[i + 1]]
            iy = [i for i in range(degrees.shape[1]) if LIDAR_GRID_Y[i] <= y < LIDAR_GRID_Y[i + 1]]
            if ix and iy and abs(a) <= np.deg2rad(135):
                degrees[ix[0], iy[0]] += 270 / LIDAR_BEAMS
        state = ep.steps["state"][k]
        np.testing.assert_allclose(state[2 : 2 + LIDAR_SECTORS], nearest, rtol=1e-6)
        np.testing.assert_allclose(state[2 + LIDAR_SECTORS : 2 + 2 * LIDAR_SECTORS], median, rtol=1e-6)
        np.testing.assert_allclose(state[2 + 2 * LIDAR_SECTORS :], np.log1p(degrees.ravel()), atol=1e-5)
        assert degrees.sum() > 10  # the scan's near returns fill cells
        assert nearest[LIDAR_SECTORS // 2] == LIDAR_RANGE  # ahead: only returns beyond range_max

    with pytest.raises(ValueError, match="'lidar' needs the lidar topic"):
        _mapping(state__features=features)
