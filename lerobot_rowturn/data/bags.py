"""Real-robot teleop logs from ROS bags as raw episodes of source ``teleop_real``.

`rosbags` reads ROS 1 (``.bag``) and ROS 2 (a folder with ``.db3`` or ``.mcap`` storage) bags without a
ROS install. A mapping file (`BagMapping`, TOML; ``bag_mappings/terrasentia.toml`` is an example) names
the topics, the task and how episodes are cut: by a ``std_msgs/Bool`` marker topic (true starts an
episode, false ends it) or by time ranges.

Each episode is resampled onto control ticks at ``fps`` from the start of its window:

- camera images, odometry, IMU and lidar: the message **nearest** in time to the tick; a tick with no such
  message within ``max_gap_s`` on one of these topics is dropped (counted per topic; the raw
  ``timestamp`` keeps the gap, so the dataset's ``info.time`` shows it);
- the command: the last one at or before the tick (**hold-last**, as the robot's base executes it);
  ticks before the first command are dropped.

Times are the messages' header stamps (``stamps = "header"``, ``Twist`` has none and uses its receipt
time) or the bag's receipt times (``"receipt"``). A message received more than ``max_gap_s`` after its
header stamp is counted late. Images are resized to ``image_size``; a ``sensor_msgs/LaserScan`` is
reduced to the lidar state features as the simulated lidar's (`lidar_features`).

What a real robot does not know (its world pose, the field, the task phase, lane and contacts, the true
velocity, success) is written as unknown (`episodes.UNKNOWN_FIELDS`), never invented.
"""

from __future__ import annotations

import math
import re
import shutil
import sqlite3
import struct
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lerobot_rowturn.constants import (
    CAMERAS,
    CONTROL_HZ,
    DIRECTIONS,
    IMAGE_SIZE,
    IMAGE_SIZE_RANGE,
    LIDAR_FEATURES,
    LIDAR_FOV_DEG,
    LIDAR_RANGE,
    LIDAR_SECTORS,
    PAPER_STATE,
    ROW_SPACING,
    ROWS_TO_SKIP,
    STATE_FEATURES,
)
from lerobot_rowturn.constants import SOURCE_TELEOP_REAL as SOURCE
from lerobot_rowturn.data.episodes import UNKNOWN_FIELDS, EpisodeWriter, unknown_value
from lerobot_rowturn.lidar_grid import occupancy_grid

MAPPINGS_DIR = Path(__file__).parent / "bag_mappings"
"""Mapping files shipped with the package, by name (``terrasentia``)."""
MESSAGE_TYPES = {
    "camera": ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"),
    "command": ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"),
    "odometry": ("nav_msgs/msg/Odometry",),
    "imu": ("sensor_msgs/msg/Imu",),
    "lidar": ("sensor_msgs/msg/LaserScan",),
    "marker": ("std_msgs/msg/Bool",),
}
"""The message types each mapped topic may carry."""
RAW_ENCODINGS = {"rgb8": (3, None), "bgr8": (3, cv2.COLOR_BGR2RGB), "mono8": (1, cv2.COLOR_GRAY2RGB)}
"""``sensor_msgs/Image`` encodings read: channels and the conversion to RGB."""
STAMPS = ("header", "receipt")


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _pair(value: Any, kind: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and all(kind(v) for v in value)


_LOW, _HIGH = IMAGE_SIZE_RANGE
KINDS = {
    "string": (lambda v: isinstance(v, str), "a string"),
    "integer": (_integer, "an integer"),
    "number": (_number, "a number"),
    "strings": (lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v), "a list of strings"),
    "ranges": (lambda v: isinstance(v, list) and all(_pair(r, _number) for r in v), "a list of [start, end]"),
    "size": (
        lambda v: _pair(v, lambda x: _integer(x) and _LOW <= x <= _HIGH),
        f"[height, width] within {_LOW}..{_HIGH} pixels",
    ),
}
"""What a mapping key may hold: a check of its TOML value, and its description for the error."""
MAPPING_SCHEMA = {
    "task": {"direction": "string", "rows_to_skip": "integer", "row_spacing": "number"},
    "topics": {**dict.fromkeys([*CAMERAS, "command", "odometry", "imu", "lidar"], "string")},
    "episodes": {"marker": "string", "ranges": "ranges"},
    "resample": {
        "fps": "integer",
        "max_gap_s": "number",
        "stamps": "string",
        "image_size": "size",
        "camera_hfov_deg": "number",
    },
    "state": {"features": "strings"},
}
"""A mapping file's tables, their keys and the `KINDS` of their values (`BagMapping` says what each means)."""
NEEDS = {"heading": "imu", **dict.fromkeys(LIDAR_FEATURES, "lidar")}
"""State features that need an optional topic."""


class BagError(ValueError):
    """A bag cannot be imported as mapped; names the bag, the topic and the time where known."""

    def __init__(self, bag: Path | str, problem: str, topic: str | None = None, time_s: float | None = None):
        where = [f"bag {bag}"] + ([f"topic {topic}"] if topic else [])
        where += [f"at {time_s:.3f} s"] if time_s is not None else []
        super().__init__(f"{', '.join(where)}: {problem}")


@dataclass(frozen=True)
class BagMapping:
    """What to read from a bag and how (the mapping file's ``[task]``, ``[topics]``, ``[episodes]``,
    ``[resample]`` and ``[state]`` tables)."""

    cameras: dict[str, str]
    """Camera (front, left, right) to its image topic, raw or compressed."""
    command: str
    """The teleop command, ``geometry_msgs/Twist`` or ``TwistStamped``: the episode's action."""
    odometry: str
    """``nav_msgs/Odometry``: its twist is the measured ``[v, omega]``, its pose the displacement."""
    imu: str | None = None
    """``sensor_msgs/Imu``, for the ``heading`` state feature."""
    lidar: str | None = None
    """``sensor_msgs/LaserScan`` of a 2-D lidar scanning counter-clockwise, 0 rad ahead, for the lidar state
    features (`LIDAR_FEATURES`)."""
    marker: str | None = None
    """``std_msgs/Bool``: true starts an episode, false ends it."""
    ranges: tuple[tuple[float, float], ...] = ()
    """Episodes as (start, end) seconds since the bag's first message (when there is no marker)."""
    direction: str = "left"
    rows_to_skip: int = 1
    row_spacing: float = ROW_SPACING
    """The field's distance (m) between rows, for the ``goal_offset`` state feature."""
    state_features: tuple[str, ...] = PAPER_STATE
    fps: int = CONTROL_HZ
    max_gap_s: float = 0.15
    stamps: str = "header"
    image_size: tuple[int, int] = IMAGE_SIZE
    """(height, width) the images are resized to."""
    camera_hfov_deg: float | None = None
    source_file: str = ""

    def __post_init__(self) -> None:
        def bad(problem: str) -> ValueError:
            return ValueError(f"mapping {self.source_file or '(inline)'}: {problem}")

        if set(self.cameras) != set(CAMERAS):
            raise bad(f"[topics] must name the cameras {list(CAMERAS)}, got {sorted(self.cameras)}")
        if (self.marker is None) == (not self.ranges):
            raise bad("[episodes] needs either marker (a topic) or ranges (start, end seconds), not both")
        for start, end in self.ranges:
            if not 0 <= start < end:
                raise bad(f"[episodes] range ({start}, {end}) must have 0 <= start < end")
        if self.direction not in DIRECTIONS:
            raise bad(f"[task] direction must be one of {list(DIRECTIONS)}, got {self.direction!r}")
        fewest, most = ROWS_TO_SKIP[0], ROWS_TO_SKIP[-1]
        if not fewest <= self.rows_to_skip <= most:
            raise bad(f"[task] rows_to_skip must be in {fewest}..{most}, got {self.rows_to_skip}")
        if not self.row_spacing > 0:
            raise bad(f"[task] row_spacing must be > 0 m, got {self.row_spacing}")
        if unknown := [f for f in self.state_features if f not in STATE_FEATURES]:
            raise bad(f"[state] features {unknown} are not of {list(STATE_FEATURES)}")
        for feature, topic in NEEDS.items():
            if feature in self.state_features and getattr(self, topic) is None:
                raise bad(f"[state] feature {feature!r} needs the {topic} topic in [topics]")
        if not 1 <= self.fps <= 50 or self.max_gap_s <= 0:
            raise bad(f"[resample] needs 1 <= fps <= 50 and max_gap_s > 0, got {self.fps}, {self.max_gap_s}")
        if self.stamps not in STAMPS:
            raise bad(f"[resample] stamps must be one of {list(STAMPS)}, got {self.stamps!r}")

    @property
    def lidar_features(self) -> tuple[str, ...]:
        """The lidar state features (`LIDAR_FEATURES`) of the state, the ones each scan is reduced to."""
        return tuple(f for f in LIDAR_FEATURES if f in self.state_features)

    @classmethod
    def load(cls, path_or_name: str | Path) -> BagMapping:
        """Read a mapping file, or a shipped one by name (`MAPPINGS_DIR`)."""
        path = Path(path_or_name)
        if not path.is_file() and (MAPPINGS_DIR / f"{path_or_name}.toml").is_file():
            path = MAPPINGS_DIR / f"{path_or_name}.toml"
        if not path.is_file():
            shipped = sorted(p.stem for p in MAPPINGS_DIR.glob("*.toml"))
            raise FileNotFoundError(f"no mapping file {path_or_name} (shipped mappings: {shipped})")
        try:
            doc = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"mapping {path}: not valid TOML ({e})") from e
        return cls.from_dict(doc, str(path))

    @staticmethod
    def check(doc: dict[str, Any], source_file: str = "") -> None:
        """Raise `ValueError` naming the table and key of the first entry of ``doc`` (a parsed mapping file)
        that `MAPPING_SCHEMA` does not have, or whose value is not of its kind."""
        if unknown := set(doc) - set(MAPPING_SCHEMA):
            tables = sorted(MAPPING_SCHEMA)
            raise ValueError(f"mapping {source_file}: unknown tables {sorted(unknown)}; tables are {tables}")
        for table, keys in MAPPING_SCHEMA.items():
            entries = doc.get(table, {})
            if not isinstance(entries, dict):
                raise ValueError(f"mapping {source_file}: [{table}] must be a table, got {entries!r}")
            for key, value in entries.items():
                if key not in keys:
                    raise ValueError(
                        f"mapping {source_file}: unknown key [{table}] {key}; [{table}] keys are {list(keys)}"
                    )
                valid, what = KINDS[keys[key]]
                if not valid(value):
                    raise ValueError(f"mapping {source_file}: [{table}] {key} must be {what}, got {value!r}")

    @classmethod
    def from_dict(cls, doc: dict[str, Any], source_file: str = "") -> BagMapping:
        cls.check(doc, source_file)
        topics = dict(doc.get("topics", {}))
        try:
            cameras = {cam: topics.pop(cam) for cam in CAMERAS}
            command, odometry = topics.pop("command"), topics.pop("odometry")
        except KeyError as e:
            raise ValueError(f"mapping {source_file}: [topics] has no {e.args[0]!r}") from None
        imu, lidar = topics.pop("imu", None), topics.pop("lidar", None)
        task, episodes, resample = doc.get("task", {}), doc.get("episodes", {}), doc.get("resample", {})
        return cls(
            cameras=cameras,
            command=command,
            odometry=odometry,
            imu=imu,
            lidar=lidar,
            marker=episodes.get("marker"),
            ranges=tuple((float(a), float(b)) for a, b in episodes.get("ranges", ())),
            state_features=tuple(doc.get("state", {}).get("features", PAPER_STATE)),
            image_size=tuple(resample.get("image_size", IMAGE_SIZE)),
            source_file=source_file,
            **{k: task[k] for k in ("direction", "rows_to_skip", "row_spacing") if k in task},
            **{k: resample[k] for k in ("fps", "max_gap_s", "stamps", "camera_hfov_deg") if k in resample},
        )

    def topics(self) -> dict[str, tuple[str, str]]:
        """Topic to (its role, the key naming it in the mapping) for every mapped topic."""
        roles = {topic: ("camera", cam) for cam, topic in self.cameras.items()}
        roles[self.command] = ("command", "command")
        roles[self.odometry] = ("odometry", "odometry")
        for key in ("imu", "lidar", "marker"):
            if (topic := getattr(self, key)) is not None:
                roles[topic] = (key, key)
        return roles


@dataclass
class _Stream:
    """One topic's messages in a window: times (ns), late receipts and the values read from them."""

    times: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)
    late: int = 0


@dataclass
class ImportReport:
    """What `import_bags` wrote and what the resampling dropped."""

    episodes: list[str] = field(default_factory=list)
    frames: int = 0
    ticks: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    """Ticks dropped because a topic had no message within ``max_gap_s`` (or no command yet)."""
    late: dict[str, int] = field(default_factory=dict)
    """Messages received more than ``max_gap_s`` after their header stamp."""
    open_at_end: int = 0
    """Episodes whose end marker never came, ended at the bag's end."""


def _count(into: dict[str, int], counts: dict[str, int]) -> None:
    for topic, n in counts.items():
        into[topic] = into.get(topic, 0) + n


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _image(msg: Any, msgtype: str, size: tuple[int, int], bag: Path, topic: str, t: float) -> np.ndarray:
    """An image message as (H, W, 3) RGB uint8 of ``size``."""
    if msgtype.endswith("CompressedImage"):
        bgr = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise BagError(bag, f"compressed image ({msg.format}) cannot be decoded", topic, t)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    else:
        if msg.encoding not in RAW_ENCODINGS:
            raise BagError(bag, f"image encoding {msg.encoding!r} is not of {list(RAW_ENCODINGS)}", topic, t)
        channels, conversion = RAW_ENCODINGS[msg.encoding]
        data = np.asarray(msg.data, np.uint8)
        if data.size != msg.height * msg.step or msg.step < msg.width * channels:
            raise BagError(
                bag, f"image data of {data.size} bytes does not fit {msg.height}x{msg.step}", topic, t
            )
        rgb = data.reshape(msg.height, msg.step)[:, : msg.width * channels].reshape(
            msg.height, msg.width, channels
        )
        rgb = cv2.cvtColor(rgb, conversion) if conversion is not None else rgb
    h, w = size
    return cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA) if rgb.shape[:2] != (h, w) else rgb


def lidar_features(
    angles: np.ndarray, ranges: np.ndarray, valid: np.ndarray, features: Iterable[str] = LIDAR_FEATURES
) -> dict[str, np.ndarray]:
    """A scan's beams reduced to each lidar feature of ``features`` (`LIDAR_FEATURES`) as the simulated
    lidar reduces them: the nearest valid return or the median return (m) in each of the state's
    `LIDAR_SECTORS` equal sectors of `LIDAR_FOV_DEG`, right to left, ranges capped at `LIDAR_RANGE`, an
    invalid beam reading it in the median (as a simulated beam without a return does), `LIDAR_RANGE` where a
    sector has no valid return; or the bird's-eye grid of the valid returns (`lidar_grid.occupancy_grid`,
    each weighing the scan's angular step). Beams outside the field of view are ignored."""
    half, width = np.deg2rad(LIDAR_FOV_DEG) / 2, np.deg2rad(LIDAR_FOV_DEG) / LIDAR_SECTORS
    step_deg = float(np.rad2deg(np.abs(np.median(np.diff(angles))))) if len(angles) > 1 else 1.0
    angles = np.angle(np.exp(1j * np.asarray(angles, np.float64)))  # wrapped to (-pi, pi]
    sector = np.floor((angles + half) / width).astype(np.int64)
    inside = (sector >= 0) & (sector < LIDAR_SECTORS)
    seen = np.asarray(valid, bool) & inside
    capped = np.where(valid, np.minimum(np.asarray(ranges, np.float64), LIDAR_RANGE), LIDAR_RANGE)
    reduced = {}
    for feature in features:
        reduction = LIDAR_FEATURES[feature]
        if reduction == "grid":
            reduced[feature] = occupancy_grid(angles, capped, seen, step_deg)
            continue
        values = np.full(LIDAR_SECTORS, LIDAR_RANGE)
        if reduction == "nearest":
            np.minimum.at(values, sector[seen], capped[seen])
        else:
            for k in np.unique(sector[seen]):
                values[k] = np.median(capped[inside & (sector == k)])
        reduced[feature] = values
    return reduced


def _scan(msg: Any, features: Iterable[str]) -> dict[str, np.ndarray]:
    """One ``LaserScan`` reduced to the lidar ``features``, by name."""
    ranges = np.asarray(msg.ranges, np.float64)
    angles = msg.angle_min + msg.angle_increment * np.arange(len(ranges))
    valid = np.isfinite(ranges) & (ranges >= msg.range_min) & (ranges <= msg.range_max)
    return lidar_features(angles, ranges, valid, features)


def _value(role: str, msg: Any, msgtype: str, m: BagMapping, bag: Path, topic: str, t: float) -> Any:
    if role == "camera":
        return _image(msg, msgtype, m.image_size, bag, topic, t)
    if role == "command":
        twist = msg.twist if msgtype.endswith("TwistStamped") else msg
        return (float(twist.linear.x), float(twist.angular.z))
    if role == "odometry":
        p, tw = msg.pose.pose, msg.twist.twist
        return (
            float(tw.linear.x),
            float(tw.angular.z),
            float(p.position.x),
            float(p.position.y),
            _yaw(p.orientation),
        )
    if role == "imu":
        return _yaw(msg.orientation)
    if role == "lidar":
        return _scan(msg, m.lidar_features)
    return bool(msg.data)


def _stamp(msg: Any, receipt: int, stamps: str) -> int:
    header = getattr(msg, "header", None)
    if stamps == "receipt" or header is None:
        return receipt
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


_READ_ERRORS: tuple[type[BaseException], ...] = (OSError, EOFError, struct.error, sqlite3.Error)


def _reader_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    return (AnyReaderError, Reader1Error, Reader2Error, *_READ_ERRORS)


class _Bag:
    """An open bag with its mapped topics checked."""

    def __init__(self, path: Path, mapping: BagMapping):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path, self.mapping, self.errors = Path(path), mapping, _reader_errors()
        if not self.path.exists():
            raise FileNotFoundError(f"no bag at {self.path}")
        try:
            self.reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self.reader.open()
        except self.errors as e:
            raise BagError(self.path, f"cannot be opened, is it truncated or not a bag? ({e})") from e
        by_topic = {c.topic: c for c in self.reader.connections}
        self.connections = {}
        for topic, (role, key) in mapping.topics().items():
            if topic not in by_topic:
                raise BagError(self.path, f"{key} topic is missing; the bag has {sorted(by_topic)}", topic)
            if by_topic[topic].msgtype not in MESSAGE_TYPES[role]:
                expected = " or ".join(MESSAGE_TYPES[role])
                raise BagError(self.path, f"message type {by_topic[topic].msgtype} is not {expected}", topic)
            self.connections[topic] = by_topic[topic]
        self.start = self.reader.start_time

    def close(self) -> None:
        self.reader.close()

    def seconds(self, ns: int) -> float:
        return (ns - self.start) / 1e9

    def read(
        self, topics: Iterable[str], start: int | None = None, stop: int | None = None
    ) -> dict[str, _Stream]:
        """The messages of ``topics`` received in [start, stop) ns, with their values."""
        streams = {t: _Stream() for t in topics}
        roles, m, last = self.mapping.topics(), self.mapping, start
        try:
            for conn, receipt, raw in self.reader.messages(
                [self.connections[t] for t in streams], start, stop
            ):
                last = receipt
                msg = self.reader.deserialize(raw, conn.msgtype)
                stream, t = streams[conn.topic], _stamp(msg, receipt, m.stamps)
                stream.late += receipt - t > m.max_gap_s * 1e9
                stream.times.append(t)
                stream.values.append(
                    _value(
                        roles[conn.topic][0],
                        msg,
                        conn.msgtype,
                        m,
                        self.path,
                        conn.topic,
                        self.seconds(t),
                    )
                )
        except self.errors as e:
            at = self.seconds(last) if last is not None else None
            raise BagError(self.path, f"cannot be read past here, is it truncated? ({e})", None, at) from e
        return streams

    def windows(self) -> tuple[list[tuple[int, int]], int]:
        """The episodes' (start, stop) ns and how many ran to the bag's end without an end marker."""
        m, end = self.mapping, self.reader.end_time + 1
        if m.marker is None:
            return [(self.start + int(a * 1e9), min(end, self.start + int(b * 1e9))) for a, b in m.ranges], 0
        marks = self.read([m.marker])[m.marker]
        windows, opened = [], None
        for t, on in zip(marks.times, marks.values, strict=True):
            if on and opened is None:
                opened = t
            elif not on and opened is not None:
                windows.append((opened, t))
                opened = None
        if opened is not None:
            windows.append((opened, end))
        if not windows:
            raise BagError(self.path, "no episode: the marker never turned true", m.marker)
        return windows, int(opened is not None)


def _nearest(times: np.ndarray, ticks: np.ndarray, max_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Index of the message nearest each tick and whether it is within ``max_gap`` ns."""
    right = (
        np.clip(np.searchsorted(times, ticks), 1, len(times) - 1) if len(times) > 1 else np.zeros_like(ticks)
    )
    left = np.maximum(right - 1, 0)
    pick = np.where(np.abs(times[left] - ticks) <= np.abs(times[right] - ticks), left, right)
    return pick, np.abs(times[pick] - ticks) <= max_gap


def _state(
    names: Sequence[str],
    odo: np.ndarray,
    imu: np.ndarray | None,
    lidar: dict[str, np.ndarray] | None,
    m: BagMapping,
) -> np.ndarray:
    """The state at each kept tick from odometry rows (v, omega, x, y, yaw), IMU yaws and the lidar
    features (`lidar_features`, each of shape (ticks, values))."""
    from lerobot_rowturn.sim.task import Task

    d, c, s = odo[:, 2:4] - odo[0, 2:4], math.cos(odo[0, 4]), math.sin(odo[0, 4])
    dx, dy = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]  # in the start pose's frame
    task = Task(start_lane=0, direction=m.direction, rows_to_skip=m.rows_to_skip)
    columns = []
    for feature in STATE_FEATURES:
        if feature not in names:
            continue
        if feature == "velocity":
            columns += [odo[:, 0], odo[:, 1]]
        elif feature == "heading":
            assert imu is not None
            columns.append(np.unwrap(imu) - imu[0])
        elif feature == "displacement":
            columns += [dx, dy]
        elif feature in LIDAR_FEATURES:
            assert lidar is not None
            columns += list(lidar[feature].T)
        elif feature == "goal":
            columns += [np.full(len(odo), float(task.turn_sign)), np.full(len(odo), float(m.rows_to_skip))]
        else:  # goal_offset
            columns.append(task.target_offset(m.row_spacing) - dy)
    return np.stack(columns, axis=1).astype(np.float32)


def _resample(bag: _Bag, window: tuple[int, int], report: ImportReport) -> dict[str, Any]:
    """One episode window as per-tick arrays: kept tick times (ns), images, command, state."""
    m, (start, stop) = bag.mapping, window
    gap = int(m.max_gap_s * 1e9)
    topics = [*m.cameras.values(), m.odometry] + [t for t in (m.imu, m.lidar) if t]
    streams = bag.read([*topics, m.command], max(bag.start, start - gap), stop + gap)
    for topic in topics + [m.command]:
        inside = [t for t in streams[topic].times if start <= t < stop]
        if not inside:
            raise BagError(bag.path, "no message inside the episode window", topic, bag.seconds(start))
    ticks = np.arange(start, stop, round(1e9 / m.fps), dtype=np.int64)
    keep, picks, dropped = np.ones(len(ticks), bool), {}, {}
    for topic in topics:
        times = np.asarray(streams[topic].times, np.int64)
        order = np.argsort(times, kind="stable")
        pick, ok = _nearest(times[order], ticks, gap)
        picks[topic], dropped[topic] = order[pick], int((~ok).sum())
        keep &= ok
    cmd_times = np.asarray(streams[m.command].times, np.int64)
    order = np.argsort(cmd_times, kind="stable")
    held = np.searchsorted(cmd_times[order], ticks, side="right") - 1
    dropped[m.command] = int((held < 0).sum())
    keep &= held >= 0
    _count(report.dropped, dropped)
    _count(report.late, {t: s.late for t, s in streams.items()})
    report.ticks += len(ticks)
    if not keep.any():
        worst = max(dropped, key=dropped.__getitem__)
        raise BagError(
            bag.path,
            f"no tick of the episode window has every topic within {m.max_gap_s} s",
            worst,
            bag.seconds(start),
        )
    odo = np.asarray(streams[m.odometry].values, np.float64)[picks[m.odometry][keep]]
    imu = np.asarray(streams[m.imu].values, np.float64)[picks[m.imu][keep]] if m.imu else None
    lidar = None
    if m.lidar:
        scans = [streams[m.lidar].values[i] for i in picks[m.lidar][keep]]
        lidar = {feature: np.stack([scan[feature] for scan in scans]) for feature in m.lidar_features}
    command = np.asarray(streams[m.command].values, np.float32)[order[held[keep]]]
    images = {cam: [streams[topic].values[i] for i in picks[topic][keep]] for cam, topic in m.cameras.items()}
    return {
        "ticks": ticks[keep],
        "images": images,
        "command": command,
        "state": _state(m.state_features, odo, imu, lidar, m),
    }


def _episode_id(bag: Path, index: int) -> str:
    return f"{SOURCE}-{re.sub(r'[^A-Za-z0-9_.-]+', '_', bag.stem if bag.is_file() else bag.name)}-{index:03d}"


def _meta(bag: _Bag, window: tuple[int, int], names: list[str]) -> dict[str, Any]:
    from lerobot_rowturn.sim.task import Task

    m = bag.mapping
    task = Task(start_lane=0, direction=m.direction, rows_to_skip=m.rows_to_skip)
    return {
        "source": SOURCE,
        "seed": None,
        "bag": str(bag.path),
        "bag_window_s": [round(bag.seconds(t), 6) for t in window],
        "mapping": m.source_file,
        "topics": {key: topic for topic, (_, key) in m.topics().items()},
        "resampling": {
            "images": "nearest",
            "odometry": "nearest",
            "imu": "nearest",
            "lidar": "nearest",
            "command": "hold-last",
            "max_gap_s": m.max_gap_s,
            "stamps": m.stamps,
        },
        "field_preset": None,
        "field_params": None,
        "field": None,
        "task": {"direction": m.direction, "rows_to_skip": m.rows_to_skip, "description": task.describe()},
        "task_string": task.describe(),
        "initial_condition": None,
        "initial_pose": None,
        "control_hz": m.fps,
        "camera_hfov_deg": m.camera_hfov_deg,
        "state_names": names,
        "robot": None,
        "unknown": list(UNKNOWN_FIELDS),
    }


def _write(out: Path, episode_id: str, meta: dict[str, Any], ep: dict[str, Any], m: BagMapping) -> Path:
    writer = EpisodeWriter(out, episode_id, meta, fps=m.fps, image_shape=m.image_size)
    unknown = {name: unknown_value(name) for name in UNKNOWN_FIELDS}
    t0 = ep["ticks"][0]
    try:
        for k, tick in enumerate(ep["ticks"]):
            writer.add(
                {cam: ep["images"][cam][k] for cam in CAMERAS},
                timestamp=(tick - t0) / 1e9,
                action=ep["command"][k],
                command=ep["command"][k],
                state=ep["state"][k],
                perturbed=False,
                **unknown,
            )
    except BaseException:
        writer.discard()
        raise
    outcome = {"success": None, "termination": "unknown", "steps": len(writer), "contacts": None}
    return writer.save(outcome)


def import_bags(
    bags: Sequence[Path | str], mapping: BagMapping, out: Path | str, progress: bool = True
) -> ImportReport:
    """Import every episode of ``bags`` into ``out`` as raw episodes. All or nothing: on an error the
    episodes this call wrote are removed again and the error, naming bag, topic and time, is raised."""
    from tqdm import tqdm

    out, report, written = Path(out), ImportReport(), []
    names = [n for f in STATE_FEATURES if f in mapping.state_features for n in STATE_FEATURES[f]]
    try:
        for path in tqdm(list(map(Path, bags)), desc="import bags", unit="bag", disable=not progress):
            bag = _Bag(path, mapping)
            try:
                windows, open_at_end = bag.windows()
                report.open_at_end += open_at_end
                for index, window in enumerate(windows):
                    ep = _resample(bag, window, report)
                    written.append(
                        _write(out, _episode_id(bag.path, index), _meta(bag, window, names), ep, mapping)
                    )
                    report.episodes.append(written[-1].name)
                    report.frames += len(ep["ticks"])
            finally:
                bag.close()
    except BaseException:
        for path in written:
            shutil.rmtree(path, ignore_errors=True)
        raise
    return report
