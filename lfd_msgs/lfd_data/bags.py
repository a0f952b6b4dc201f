"""Demonstrations <-> rosbag2 bags in MCAP storage (a folder with ``metadata.yaml`` and ``.mcap``).

Bags are written and read with the ``rosbags`` library (one serializer for both directions), so
they are readable by ``rosbags``, by ``mcap`` + ``mcap-ros2-support`` and by a real
``ros2 bag info/play``. A bag holds the processed demonstration on :data:`DEMONSTRATION_TOPIC`
(``lfd_msgs/msg/Demonstration``) and, optionally, the raw topics it was made from.

Live rclpy messages are converted to rosbags' message classes field by field
(:func:`rclpy_to_rosbags`), never via rclpy's serializer (whose CDR padding rosbags rejects).
"""
from __future__ import annotations

import dataclasses
import importlib
import os
import pathlib
from typing import Any, Iterable, Iterator

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lfd_data.model import DataError, Demonstration

DEMONSTRATION_TOPIC = "/lfd/demonstration"
DEMONSTRATION_TYPE = "lfd_msgs/msg/Demonstration"
BAG_VERSION = 9

_PRIMITIVE_DTYPES = {
    "double": np.float64, "float64": np.float64, "float": np.float32, "float32": np.float32,
    "int8": np.int8, "uint8": np.uint8, "byte": np.uint8, "octet": np.uint8, "char": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "boolean": np.bool_, "bool": np.bool_,
}
_TYPESTORE = None


def _msg_dir() -> pathlib.Path:
    """The lfd_msgs ``msg/`` folder: from the ament index, else beside the sources."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = pathlib.Path(prefix) / "share" / "lfd_msgs" / "msg"
        if candidate.is_dir():
            return candidate
    candidate = pathlib.Path(__file__).resolve().parent.parent / "msg"
    if candidate.is_dir():
        return candidate
    raise DataError("cannot find the lfd_msgs message definitions (is the workspace built and the overlay applied?)")


def typestore():
    """A rosbags typestore for ROS 2 Jazzy with the lfd_msgs types registered."""
    global _TYPESTORE
    if _TYPESTORE is None:
        store = get_typestore(Stores.ROS2_JAZZY)
        types: dict = {}
        for path in sorted(_msg_dir().glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"lfd_msgs/msg/{path.stem}"))
        store.register(types)
        _TYPESTORE = store
    return _TYPESTORE


# -- rclpy <-> rosbags message objects --------------------------------------------------------
def _rclpy_type_name(msg: Any) -> str:
    module = type(msg).__module__.split(".")
    return f"{module[0]}/{module[1]}/{type(msg).__name__}"


def rclpy_to_rosbags(msg: Any) -> Any:
    """Convert an rclpy message instance to the equivalent rosbags message object."""
    store = typestore()
    cls = store.types[_rclpy_type_name(msg)]
    kwargs = {}
    for name, ftype in msg.get_fields_and_field_types().items():
        kwargs[name] = _to_rosbags_value(getattr(msg, name), ftype)
    return cls(**kwargs)


def _to_rosbags_value(value: Any, ftype: str) -> Any:
    inner = ftype
    is_seq = False
    if ftype.startswith("sequence<"):
        inner, is_seq = ftype[len("sequence<"):-1].split(",")[0], True
    elif ftype.endswith("]"):
        inner, is_seq = ftype[: ftype.index("[")], True
    if inner in _PRIMITIVE_DTYPES:
        if is_seq:
            return np.asarray(list(value) if not isinstance(value, np.ndarray) else value, dtype=_PRIMITIVE_DTYPES[inner])
        return value
    if inner.startswith("string") or inner.startswith("wstring"):
        return list(value) if is_seq else value
    if is_seq:
        return [rclpy_to_rosbags(v) for v in value]
    return rclpy_to_rosbags(value)


def rosbags_to_rclpy(obj: Any) -> Any:
    """Convert a rosbags message object to the equivalent rclpy message instance."""
    pkg, kind, name = obj.__msgtype__.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    kwargs = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, list) and v and dataclasses.is_dataclass(v[0]):
            v = [rosbags_to_rclpy(x) for x in v]
        elif dataclasses.is_dataclass(v):
            v = rosbags_to_rclpy(v)
        kwargs[f.name] = v
    return cls(**kwargs)


# -- writing ----------------------------------------------------------------------------------
class BagWriter:
    """Write a new rosbag2 MCAP bag; refuses to touch an existing path.

    >>> with BagWriter(path) as bag:
    ...     bag.write("/joint_states", joint_state_msg, t_ns)
    ...     bag.write_demonstration(demo)
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data")
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[tuple[str, str], Any] = {}

    def __enter__(self) -> "BagWriter":
        self._writer.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> "BagWriter":
        return self.__enter__()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _connection(self, topic: str, msgtype: str):
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(topic, msgtype, typestore=typestore())
        return self._connections[key]

    def write(self, topic: str, msg: Any, timestamp_ns: int) -> None:
        """Write one message (an rclpy message or a rosbags message object)."""
        obj = msg if hasattr(msg, "__msgtype__") else rclpy_to_rosbags(msg)
        conn = self._connection(topic, obj.__msgtype__)
        self._writer.write(conn, int(timestamp_ns), typestore().serialize_cdr(obj, obj.__msgtype__))

    def write_demonstration(self, demo: Demonstration, timestamp_ns: int | None = None) -> None:
        from lfd_data.conversions import demonstration_to_msg

        demo.validate()
        stamp = demo.start_ns + int(round(demo.times[-1] * 1e9)) if timestamp_ns is None else timestamp_ns
        self.write(DEMONSTRATION_TOPIC, demonstration_to_msg(demo), stamp)


def write_demonstration_bag(path: str | os.PathLike, demo: Demonstration,
                            raw: Iterable[tuple[str, Any, int]] = ()) -> pathlib.Path:
    """Write ``demo`` (and raw ``(topic, msg, t_ns)`` messages) to a new bag at ``path``."""
    with BagWriter(path) as bag:
        for topic, msg, t_ns in raw:
            bag.write(topic, msg, t_ns)
        bag.write_demonstration(demo)
    return pathlib.Path(path)


# -- reading ----------------------------------------------------------------------------------
def _open_reader(path: str | os.PathLike) -> Reader:
    p = pathlib.Path(path)
    if not p.exists():
        raise DataError(f"bag {p} does not exist")
    if not (p / "metadata.yaml").is_file():
        raise DataError(f"{p} is not a rosbag2 bag folder (no metadata.yaml)")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises several types for malformed bags
        raise DataError(f"cannot read bag {p}: {exc}") from exc
    return reader


def iter_messages(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, timestamp_ns, rosbags message object)`` in time order."""
    reader = _open_reader(path)
    try:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        store = typestore()
        for conn, t_ns, raw in reader.messages(connections=conns):
            try:
                obj = store.deserialize_cdr(raw, conn.msgtype)
            except Exception as exc:
                raise DataError(f"bag {path}: cannot decode a {conn.msgtype} message on {conn.topic}: {exc}") from exc
            yield conn.topic, t_ns, obj
    finally:
        reader.close()


def read_demonstrations(path: str | os.PathLike) -> list[Demonstration]:
    """All demonstrations stored in the bag at ``path`` (``source_bag`` set to ``path``)."""
    from lfd_data.conversions import demonstration_from_msg

    demos = []
    for _, _, obj in iter_messages(path, [DEMONSTRATION_TOPIC]):
        d = demonstration_from_msg(obj)
        d.source_bag = str(path)
        demos.append(d.validate())
    if not demos:
        raise DataError(f"bag {path} holds no demonstration on {DEMONSTRATION_TOPIC}")
    return demos


def read_demonstration(path: str | os.PathLike) -> Demonstration:
    demos = read_demonstrations(path)
    if len(demos) != 1:
        raise DataError(f"bag {path} holds {len(demos)} demonstrations; expected one")
    return demos[0]


def load_demonstrations(paths: Iterable[str | os.PathLike]) -> list[Demonstration]:
    """Demonstrations from several bags (each path a bag folder, or a folder of bag folders)."""
    demos: list[Demonstration] = []
    for p in paths:
        p = pathlib.Path(p)
        if p.is_dir() and not (p / "metadata.yaml").exists():
            subs = sorted(x for x in p.iterdir() if (x / "metadata.yaml").is_file())
            if not subs:
                raise DataError(f"{p} holds no bag folders")
            for s in subs:
                demos.extend(read_demonstrations(s))
        else:
            demos.extend(read_demonstrations(p))
    ids = [d.demo_id for d in demos]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise DataError(f"demonstration ids occur in several bags: {dup}")
    return demos
