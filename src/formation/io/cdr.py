"""The ROS 2 messages of :mod:`formation.io.mcap_export` as CDR bytes (what ROS 2 puts on the wire and in bags).

Plain little-endian CDR: the four bytes ``00 01 00 00`` (the encapsulation
header), then the fields in the order of the ``.msg`` definitions
(:mod:`formation.io.ros2_msgs`), each aligned to its size counted from the
end of the header; a string is its ``uint32`` length with the terminating NUL,
its UTF-8 bytes and the NUL; a sequence its ``uint32`` count and the items; a
fixed-size array the items only. Each encoder writes one message type and
takes plain numbers (no dictionaries), so that a run of many samples is
encoded quickly.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "Marker",
    "clock",
    "marker_array",
    "odometry",
    "string",
    "tf_message",
    "twist",
]

_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian
_NS = 1_000_000_000
_ZEROS36 = struct.pack("<36d", *([0.0] * 36))


class _Writer:
    """A CDR buffer: fields appended with their alignment."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_HEADER)

    def align(self, size: int) -> None:
        self.buf += b"\0" * (-(len(self.buf) - 4) % size)

    def pack(self, size: int, fmt: str, *values: float) -> None:
        """Values of one ``size`` (``fmt``: their struct codes, without ``<``)."""
        self.align(size)
        self.buf += struct.pack("<" + fmt, *values)

    def raw(self, size: int, data: bytes) -> None:
        """Bytes already packed (items of ``size`` bytes)."""
        self.align(size)
        self.buf += data

    def string(self, text: str) -> None:
        data = text.encode("utf-8")
        self.pack(4, "I", len(data) + 1)
        self.buf += data + b"\0"

    def stamp(self, ns: int) -> None:
        """``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
        self.pack(4, "iI", ns // _NS, ns % _NS)

    def header(self, ns: int, frame: str) -> None:
        """``std_msgs/Header``."""
        self.stamp(ns)
        self.string(frame)

    def done(self) -> bytes:
        return bytes(self.buf)


def _yaw(theta: float) -> tuple[float, float]:
    """``(z, w)`` of the quaternion of a rotation by ``theta`` about ``z`` (``w >= 0``)."""
    z, w = math.sin(theta / 2), math.cos(theta / 2)
    return (-z, -w) if w < 0 else (z, w)


def odometry(ns: int, frame: str, child: str, x: float, y: float, theta: float, v: float, omega: float) -> bytes:
    """``nav_msgs/msg/Odometry``: pose ``(x, y, theta)`` in ``frame``, twist ``(v, omega)`` in ``child``.

    The covariances are zeros.
    """
    z, w = _yaw(theta)
    out = _Writer()
    out.header(ns, frame)
    out.string(child)
    out.pack(8, "7d", x, y, 0.0, 0.0, 0.0, z, w)
    out.raw(8, _ZEROS36)
    out.pack(8, "6d", v, 0.0, 0.0, 0.0, 0.0, omega)
    out.raw(8, _ZEROS36)
    return out.done()


def twist(v: float, omega: float) -> bytes:
    """``geometry_msgs/msg/Twist``: speed ``v`` along ``x``, turn rate ``omega`` about ``z``."""
    out = _Writer()
    out.pack(8, "6d", v, 0.0, 0.0, 0.0, 0.0, omega)
    return out.done()


def tf_message(ns: int, frame: str, children: Sequence[str], poses: Sequence[Sequence[float]]) -> bytes:
    """``tf2_msgs/msg/TFMessage``: one transform ``frame -> child`` per child, at pose ``(x, y, theta)``."""
    out = _Writer()
    out.pack(4, "I", len(children))
    for child, (x, y, theta) in zip(children, poses, strict=True):
        z, w = _yaw(theta)
        out.header(ns, frame)
        out.string(child)
        out.pack(8, "7d", x, y, 0.0, 0.0, 0.0, z, w)
    return out.done()


def clock(ns: int) -> bytes:
    """``rosgraph_msgs/msg/Clock``."""
    out = _Writer()
    out.stamp(ns)
    return out.done()


def string(text: str) -> bytes:
    """``std_msgs/msg/String``."""
    out = _Writer()
    out.string(text)
    return out.done()


@dataclass(frozen=True)
class Marker:
    """The fields of a ``visualization_msgs/msg/Marker`` that are set (action ADD, lifetime forever).

    ``pose`` is ``(x, y, z, theta)`` (a rotation about ``z``), ``scale``
    ``(x, y, z)``, ``color`` ``(r, g, b, a)`` in ``[0, 1]``.
    """

    frame: str
    ns: str
    id: int
    type: int
    pose: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    frame_locked: bool = False
    text: str = ""


def _marker(out: _Writer, stamp: int, m: Marker) -> None:
    z, w = _yaw(m.pose[3])
    out.header(stamp, m.frame)
    out.string(m.ns)
    out.pack(4, "iii", m.id, m.type, 0)  # action ADD
    out.pack(8, "10d", *m.pose[:3], 0.0, 0.0, z, w, *m.scale)
    out.pack(4, "4f", *m.color)
    out.pack(4, "iI", 0, 0)  # lifetime: 0, forever
    out.pack(1, "B", int(m.frame_locked))
    out.pack(4, "II", 0, 0)  # no points, no colors
    out.string("")  # texture_resource
    out.header(0, "")  # texture: an empty sensor_msgs/CompressedImage
    out.string("")
    out.pack(4, "II", 0, 0)  # its data; no uv_coordinates
    out.string(m.text)
    out.string("")  # mesh_resource
    out.string("")  # mesh_file: filename, data
    out.pack(4, "I", 0)
    out.pack(1, "B", 0)  # mesh_use_embedded_materials


def marker_array(stamp: int, markers: Sequence[Marker]) -> bytes:
    """``visualization_msgs/msg/MarkerArray`` of ``markers``, each stamped ``stamp``."""
    out = _Writer()
    out.pack(4, "I", len(markers))
    for m in markers:
        _marker(out, stamp, m)
    return out.done()
