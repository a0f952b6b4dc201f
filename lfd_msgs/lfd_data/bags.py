"""Demonstrations <-> rosbag2 bags in MCAP storage (a folder with ``metadata.yaml`` and ``.mcap``).

Bags are written and read with the ``rosbags`` library (one serializer for both directions), so
they are readable by ``rosbags``, by ``mcap`` + ``mcap-ros2-support`` and by a real
``ros2 bag info/play``. A bag holds the processed demonstration on :data:`DEMONSTRATION_TOPIC`
(``lfd_msgs/msg/Demonstration``) and, optionally, the raw topics it was made from.

Two writers:

- :class:`BagWriter`: a plain bag written in one go (indexed, chunked MCAP; optional zstd chunk
  compression). Nothing is readable until it is closed.
- :class:`JournalBagWriter`: the crash-safe writer of the demo recorder. Every record is appended
  to the ``.mcap`` together with a fresh ``DataEnd + Footer + magic`` tail in ONE ``pwrite`` at
  the end of the data section, so the file on disk is a complete, valid (unindexed) MCAP after
  every message: a SIGKILL of the writer leaves the bag readable by rosbags, ``mcap`` and
  ``ros2 bag``. ``metadata.yaml`` is written at open, rewritten atomically whenever a topic is
  added and at least every ``refresh_s`` seconds, and carries ``custom_data`` (``lfd.state`` =
  ``recording`` until closed, plus what the writer was told, e.g. the recording parameters). On
  :meth:`JournalBagWriter.close` the journal is :func:`finalize_bag`-ed in place into an indexed,
  zstd-compressed bag. :func:`rebuild_metadata` (``lfd bag repair``) recomputes ``metadata.yaml``
  from the ``.mcap`` and recovers the longest readable prefix of a damaged file.

Live rclpy messages are converted to rosbags' message classes field by field
(:func:`rclpy_to_rosbags`), never via rclpy's serializer (whose CDR padding rosbags rejects).
"""
from __future__ import annotations

import dataclasses
import importlib
import os
import pathlib
import shutil
import struct
import time
from typing import Any, Iterable, Iterator

import numpy as np
import yaml
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lfd_data.model import DataError, Demonstration

DEMONSTRATION_TOPIC = "/lfd/demonstration"
DEMONSTRATION_TYPE = "lfd_msgs/msg/Demonstration"
BAG_VERSION = 9
STATE_KEY = "lfd.state"          # custom_data key: "recording" while a journal is open, "complete" when closed
STATE_RECORDING = "recording"
STATE_COMPLETE = "complete"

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

    def __init__(self, path: str | os.PathLike, compress: bool = False,
                 custom_data: dict[str, str] | None = None) -> None:
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data")
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:  # zstd inside the MCAP chunks (what ros2 bag calls storage-level compression)
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self._writer.set_custom_data(str(k), str(v))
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


# -- crash-safe writing -----------------------------------------------------------------------
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_DATA_END = 0x01, 0x02, 0x03, 0x04, 0x05, 0x0F


def _mcap_str(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _mcap_record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


# DataEnd (crc 0 = not computed) + Footer (no summary: readers scan the data section) + magic.
_MCAP_TAIL = (_mcap_record(_OP_DATA_END, struct.pack("<I", 0))
              + _mcap_record(_OP_FOOTER, struct.pack("<QQI", 0, 0, 0)) + _MCAP_MAGIC)


def _metadata_dict(topics: list[dict], counts: list[int], start_ns: int, end_ns: int,
                   file_name: str, custom: dict[str, str]) -> dict:
    total = int(sum(counts))
    duration = max(0, int(end_ns) - int(start_ns)) if total else 0
    start = int(start_ns) if total else 0
    return {"rosbag2_bagfile_information": {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"], "serialization_format": "cdr",
                                "offered_qos_profiles": [], "type_description_hash": t["hash"]},
             "message_count": int(c)}
            for t, c in zip(topics, counts)],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": dict(custom) or None,
        "ros_distro": "jazzy",
    }}


def _write_yaml_atomically(path: pathlib.Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        yaml.safe_dump(data, f, default_flow_style=False, sort_keys=False)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class JournalBagWriter:
    """A rosbag2 MCAP bag that is readable on disk after every message (crash-safe recording).

    Same calls as :class:`BagWriter` (``open``/``write``/``write_demonstration``/``close``, and
    a context manager). Timestamps must not decrease (an unindexed MCAP is read in file order);
    a decreasing one raises :class:`DataError`. ``custom_data`` goes to ``metadata.yaml``
    (strings), with ``lfd.state`` = ``recording`` until :meth:`close`. ``close(finalize=True)``
    turns the journal into an indexed, zstd-compressed bag in place (:func:`finalize_bag`).
    """

    def __init__(self, path: str | os.PathLike, custom_data: dict[str, str] | None = None,
                 refresh_s: float = 1.0) -> None:
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data")
        self.custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.custom[STATE_KEY] = STATE_RECORDING
        self.refresh_s = float(refresh_s)
        self._fd: int | None = None
        self._end = 0
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._topics: list[dict] = []
        self._counts: list[int] = []
        self._start_ns = 2**63 - 1
        self._last_ns = 0
        self._last_refresh = 0.0
        self.message_count = 0

    @property
    def mcap_path(self) -> pathlib.Path:
        return self.path / f"{self.path.name}.mcap"

    # -- life cycle -------------------------------------------------------------------------
    def __enter__(self) -> "JournalBagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> "JournalBagWriter":
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data") from None
        except OSError as exc:
            raise DataError(f"cannot create bag folder {self.path}: {exc}") from exc
        self._fd = os.open(self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        header = _MCAP_MAGIC + _mcap_record(_OP_HEADER, _mcap_str("ros2") + _mcap_str("lfd_data.bags.JournalBagWriter"))
        os.pwrite(self._fd, header + _MCAP_TAIL, 0)
        self._end = len(header)
        os.fsync(self._fd)
        self.refresh_metadata()
        return self

    def close(self, finalize: bool = True, compress: bool = True, mark_complete: bool = True) -> pathlib.Path:
        """Mark the bag complete; with ``finalize`` rewrite it indexed (and zstd-compressed).

        ``mark_complete=False`` only flushes and closes the file, leaving ``lfd.state`` at
        ``recording`` (for a recording cut short: ``lfd bag repair`` completes it).
        """
        if self._fd is None:
            return self.path
        if mark_complete:
            self.custom[STATE_KEY] = STATE_COMPLETE
        os.fsync(self._fd)
        os.close(self._fd)
        self._fd = None
        self.refresh_metadata()
        if finalize and mark_complete:
            finalize_bag(self.path, compress=compress)
        return self.path

    # -- writing ----------------------------------------------------------------------------
    def _append(self, record: bytes) -> None:
        # One pwrite of record + tail over the old tail: the file is a valid MCAP before and after.
        os.pwrite(self._fd, record + _MCAP_TAIL, self._end)
        self._end += len(record)

    def _channel(self, topic: str, msgtype: str) -> int:
        key = (topic, msgtype)
        if key in self._channels:
            return self._channels[key]
        store = typestore()
        if msgtype not in self._schemas:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            sid = len(self._schemas) + 1
            self._append(_mcap_record(_OP_SCHEMA, struct.pack("<H", sid) + _mcap_str(msgtype) + _mcap_str("ros2msg") + _mcap_str(msgdef)))
            self._schemas[msgtype] = sid
        cid = len(self._channels) + 1
        meta = _mcap_str("offered_qos_profiles") + _mcap_str("[]")
        body = (struct.pack("<HH", cid, self._schemas[msgtype]) + _mcap_str(topic) + _mcap_str("cdr")
                + struct.pack("<I", len(meta)) + meta)
        self._append(_mcap_record(_OP_CHANNEL, body))
        self._channels[key] = cid
        self._topics.append({"name": topic, "type": msgtype, "hash": store.hash_rihs01(msgtype)})
        self._counts.append(0)
        self.refresh_metadata()  # a reader only sees topics listed in metadata.yaml
        return cid

    def write(self, topic: str, msg: Any, timestamp_ns: int) -> None:
        """Append one message (rclpy or rosbags object); on disk and readable when this returns."""
        if self._fd is None:
            raise DataError(f"bag {self.path} is not open for writing")
        t = int(timestamp_ns)
        if t < self._last_ns:
            raise DataError(f"bag {self.path}: timestamp {t} on {topic} is before the previous one ({self._last_ns})")
        obj = msg if hasattr(msg, "__msgtype__") else rclpy_to_rosbags(msg)
        cid = self._channel(topic, obj.__msgtype__)
        data = typestore().serialize_cdr(obj, obj.__msgtype__)
        seq = self._counts[cid - 1]
        self._append(_mcap_record(_OP_MESSAGE, struct.pack("<HIQQ", cid, seq & 0xFFFFFFFF, t, t) + bytes(data)))
        self._counts[cid - 1] += 1
        self.message_count += 1
        self._start_ns = min(self._start_ns, t)
        self._last_ns = t
        if time.monotonic() - self._last_refresh >= self.refresh_s:
            self.refresh_metadata()

    def write_demonstration(self, demo: Demonstration, timestamp_ns: int | None = None) -> None:
        from lfd_data.conversions import demonstration_to_msg

        demo.validate()
        stamp = demo.start_ns + int(round(demo.times[-1] * 1e9)) if timestamp_ns is None else int(timestamp_ns)
        self.write(DEMONSTRATION_TOPIC, demonstration_to_msg(demo), max(stamp, self._last_ns))

    def set_custom(self, key: str, value: str) -> None:
        self.custom[str(key)] = str(value)
        if self._fd is not None:
            self.refresh_metadata()

    def refresh_metadata(self) -> None:
        """Rewrite metadata.yaml atomically (and flush the .mcap to disk)."""
        if self._fd is not None:
            os.fsync(self._fd)
        _write_yaml_atomically(self.path / "metadata.yaml",
                               _metadata_dict(self._topics, self._counts, self._start_ns, self._last_ns,
                                              self.mcap_path.name, self.custom))
        self._last_refresh = time.monotonic()


def bag_custom_data(path: str | os.PathLike) -> dict[str, str]:
    """``custom_data`` of a bag's metadata.yaml (empty if none)."""
    p = pathlib.Path(path) / "metadata.yaml"
    try:
        info = yaml.safe_load(p.read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read {p}: {exc}") from exc
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def _mcap_files(path: pathlib.Path) -> list[pathlib.Path]:
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise DataError(f"bag {path} holds no .mcap file")
    return files


def scan_mcap(file: str | os.PathLike) -> tuple[list[tuple[str, str, int, bytes]], bool]:
    """Read every message of an MCAP file by scanning its records, tolerating a damaged end.

    Returns ``([(topic, msgtype, timestamp_ns, cdr_bytes), ...], complete)``: ``complete`` is
    False when the file ends inside a record or without the closing magic (then the messages
    are those of the longest readable prefix). Chunked files (compressed or not) are handled.
    """
    from rosbags.rosbag2.storage_mcap import decompress

    data = pathlib.Path(file).read_bytes()
    if not data.startswith(_MCAP_MAGIC):
        raise DataError(f"{file} is not an MCAP file (bad magic)")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    out: list[tuple[str, str, int, bytes]] = []
    complete = False

    def parse(buf: bytes, pos: int, end: int, top: bool) -> int:
        nonlocal complete
        while pos + 9 <= end:
            op, length = struct.unpack_from("<BQ", buf, pos)
            body_start, body_end = pos + 9, pos + 9 + length
            if body_end > end:
                return pos  # truncated record
            body = buf[body_start:body_end]
            if op == _OP_SCHEMA:
                sid, = struct.unpack_from("<H", body, 0)
                n, = struct.unpack_from("<I", body, 2)
                schemas[sid] = body[6:6 + n].decode()
            elif op == _OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body, 0)
                n, = struct.unpack_from("<I", body, 4)
                channels[cid] = (body[8:8 + n].decode(), schemas.get(sid, ""))
            elif op == _OP_MESSAGE:
                cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", body, 0)
                if cid in channels:
                    out.append((channels[cid][0], channels[cid][1], log_time, bytes(body[22:])))
            elif op == 0x06 and top:  # chunk
                start, endt, usize, crc = struct.unpack_from("<QQQI", body, 0)
                n, = struct.unpack_from("<I", body, 28)
                comp = body[32:32 + n].decode()
                csize, = struct.unpack_from("<Q", body, 32 + n)
                raw = body[40 + n:40 + n + csize]
                inner = decompress(raw, comp, usize, crc) if comp else raw
                parse(inner, 0, len(inner), False)
            elif op == _OP_FOOTER and top:
                complete = data.endswith(_MCAP_MAGIC) and body_end + 8 == len(data)
                return body_end
            pos = body_end
        return pos

    parse(data, len(_MCAP_MAGIC), len(data), True)
    return out, complete


def rebuild_metadata(path: str | os.PathLike, custom_data: dict[str, str] | None = None) -> dict:
    """Recompute a bag's metadata.yaml from its .mcap (``lfd bag repair``).

    If the .mcap is damaged (cut inside a record, e.g. by a power loss), its longest readable
    prefix is rewritten as a valid journal MCAP first (the damaged original is kept beside it as
    ``<name>.mcap.damaged``). Returns a summary dict (topics, counts, complete, recovered).
    """
    p = pathlib.Path(path)
    if not p.is_dir():
        raise DataError(f"bag {p} does not exist or is not a folder")
    files = _mcap_files(p)
    if len(files) != 1:
        raise DataError(f"bag {p} has {len(files)} .mcap files; lfd writes one per bag")
    f = files[0]
    msgs, complete = scan_mcap(f)
    old_custom: dict[str, str] = {}
    try:
        old_custom = bag_custom_data(p)
    except DataError:
        pass
    custom = {**old_custom, **(custom_data or {})}
    if not complete:
        damaged = f.with_name(f.name + ".damaged")
        if damaged.exists():
            raise DataError(f"bag {p}: {damaged} exists already; move it away before repairing again")
        tmp_dir = p.parent / f".{p.name}.repair-{os.getpid()}"
        if tmp_dir.exists():
            shutil.rmtree(tmp_dir)
        w = JournalBagWriter(tmp_dir, refresh_s=1e9)
        w.open()
        store = typestore()
        last = 0
        for topic, msgtype, t, raw in sorted(msgs, key=lambda m: m[2]):
            w.write(topic, store.deserialize_cdr(raw, msgtype), max(t, last))
            last = max(t, last)
        w.close(finalize=False)
        os.replace(f, damaged)
        os.replace(w.mcap_path, f)
        shutil.rmtree(tmp_dir)
    topics: list[dict] = []
    counts: list[int] = []
    index: dict[tuple[str, str], int] = {}
    store = typestore()
    for topic, msgtype, _, _ in msgs:
        if (topic, msgtype) not in index:
            index[(topic, msgtype)] = len(topics)
            topics.append({"name": topic, "type": msgtype,
                           "hash": store.hash_rihs01(msgtype) if msgtype in store.types else ""})
            counts.append(0)
        counts[index[(topic, msgtype)]] += 1
    stamps = [m[2] for m in msgs]
    _write_yaml_atomically(p / "metadata.yaml",
                           _metadata_dict(topics, counts, min(stamps, default=0), max(stamps, default=0), f.name, custom))
    return {"topics": {t["name"]: c for t, c in zip(topics, counts)}, "complete": complete,
            "recovered": not complete, "message_count": len(msgs)}


def finalize_bag(path: str | os.PathLike, compress: bool = True,
                 extra: Iterable[tuple[str, Any, int]] = (), custom_data: dict[str, str] | None = None) -> pathlib.Path:
    """Rewrite a bag in place as an indexed, chunked MCAP (zstd chunks with ``compress``).

    Messages and ``custom_data`` are kept as they are; ``extra`` ``(topic, msg, t_ns)`` messages
    (rclpy or rosbags objects) are added and ``custom_data`` entries updated. The new .mcap is built beside the bag and
    moved over the old one with an atomic rename, then metadata.yaml is replaced atomically, so
    a crash at any point leaves a readable bag.
    """
    p = pathlib.Path(path)
    custom = {**bag_custom_data(p), **{str(k): str(v) for k, v in (custom_data or {}).items()}}
    files = _mcap_files(p)
    msgs, complete = scan_mcap(files[0])
    if not complete or len(files) != 1:
        raise DataError(f"bag {p} is damaged; run `lfd bag repair {p}` first")
    tmp_dir = p.parent / f".{p.name}.finalize-{os.getpid()}"
    if tmp_dir.exists():
        shutil.rmtree(tmp_dir)
    store = typestore()
    writer = Writer(tmp_dir, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for k, v in custom.items():
        writer.set_custom_data(k, v)
    writer.open()
    conns: dict[tuple[str, str], Any] = {}
    for topic, msgtype, t, raw in msgs:
        if (topic, msgtype) not in conns:
            conns[(topic, msgtype)] = writer.add_connection(topic, msgtype, typestore=store)
        writer.write(conns[(topic, msgtype)], t, raw)
    for topic, msg, t in extra:
        obj = msg if hasattr(msg, "__msgtype__") else rclpy_to_rosbags(msg)
        if (topic, obj.__msgtype__) not in conns:
            conns[(topic, obj.__msgtype__)] = writer.add_connection(topic, obj.__msgtype__, typestore=store)
        writer.write(conns[(topic, obj.__msgtype__)], int(t), store.serialize_cdr(obj, obj.__msgtype__))
    writer.close()
    target = p / f"{p.name}.mcap"
    os.replace(tmp_dir / f"{tmp_dir.name}.mcap", target.with_name(target.name + ".tmp"))
    with open(target.with_name(target.name + ".tmp"), "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(target.with_name(target.name + ".tmp"), target)
    for old in files:
        if old != target:
            old.unlink()
    info = yaml.safe_load((tmp_dir / "metadata.yaml").read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = [target.name]
    for f in info["rosbag2_bagfile_information"].get("files", []):
        f["path"] = target.name
    _write_yaml_atomically(p / "metadata.yaml", info)
    shutil.rmtree(tmp_dir)
    return p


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
        if not conns:  # rosbags reads every topic when given no connections
            return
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
            # hidden folders are no bags (e.g. the temporary ones finalize_bag/rebuild_metadata use)
            subs = sorted(x for x in p.iterdir() if not x.name.startswith(".") and (x / "metadata.yaml").is_file())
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
