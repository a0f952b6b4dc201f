"""Demonstrations <-> rosbag2 bags in MCAP storage (a folder with ``metadata.yaml`` and ``.mcap``).

Messages are (de)serialised with ``rosbags``' typestore (one serializer for both directions);
bags are readable by ``rosbags``, by ``mcap`` + ``mcap-ros2-support`` and by a real
``ros2 bag info/play``. A bag holds the processed demonstration on :data:`DEMONSTRATION_TOPIC`
(``lfd_msgs/msg/Demonstration``) and, optionally, the raw topics it was made from.

Bags are written with the ``mcap`` library (:class:`JournalBagWriter`, :class:`BagWriter`) in
the layout of ``ros2 bag record`` with MCAP storage: chunks of at most :data:`CHUNK_SECONDS` of
recording (zstd-compressed for recordings), each flushed to disk as it closes, then the summary
(chunk and message indexes, statistics) and footer at close. So a crash, a power loss or a cut
file loses at most about one second of recording: :func:`scan_mcap` reads a cut or unfinished file
record by record with mcap's stream reader, :func:`iter_messages` falls back to it for a bag whose
recording never closed, and :func:`rebuild_metadata` + :func:`finalize_bag` (``lfd bag repair``)
make it a complete bag again. Complete bags are read with ``rosbags``. ``metadata.yaml`` is
written atomically (:mod:`lfd_data.atomic`) and carries ``custom_data``: ``lfd.state`` =
``recording`` until a recording is closed.

Live rclpy messages are converted to rosbags' message classes field by field
(:func:`rclpy_to_rosbags`), never via rclpy's serializer (whose CDR padding rosbags rejects).
"""
from __future__ import annotations

import dataclasses
import importlib
import os
import pathlib
import shutil
import time
from typing import Any, Iterable, Iterator

import numpy as np
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lfd_data.model import DataError, Demonstration

DEMONSTRATION_TOPIC = "/lfd/demonstration"
DEMONSTRATION_TYPE = "lfd_msgs/msg/Demonstration"
BAG_VERSION = 9
STATE_KEY = "lfd.state"          # custom_data key: "recording" while a journal is open, "complete" when closed
STATE_RECORDING = "recording"
STATE_COMPLETE = "complete"
INTERRUPTED_KEY = "lfd.interrupted"   # custom_data: why a recording was cut short (the robot went silent, a write failed)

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
CHUNK_SECONDS = 1.0          # a chunk spans at most this much recording time and is on disk at most this late
CHUNK_BYTES = 256 * 1024     # and holds at most about this many (uncompressed) bytes
_MCAP_MAGIC = b"\x89MCAP0\r\n"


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
    from lfd_data.atomic import write_text

    write_text(path, yaml.safe_dump(data, default_flow_style=False, sort_keys=False))


class JournalBagWriter:
    """A rosbag2 bag (``metadata.yaml`` + one ``.mcap``) written with the ``mcap`` library so that a
    crash or a cut loses at most about :data:`CHUNK_SECONDS` of recording.

    The ``.mcap`` is chunked (zstd per chunk with ``compress``): a chunk is closed, written,
    flushed and (``durable``) ``fsync``-ed as soon as it spans ``chunk_s`` seconds of message time,
    ``chunk_s`` seconds of wall time have passed since the last flush, or it holds ``chunk_bytes``.
    So at any moment the file on disk is the MCAP header plus complete chunks up to at most
    ``chunk_s`` ago: after a SIGKILL or a power loss :func:`scan_mcap` (mcap's stream reader,
    record by record) reads every complete chunk, :func:`iter_messages` falls back to it, and
    ``lfd bag repair`` (:func:`rebuild_metadata` + :func:`finalize_bag`) makes it a complete bag
    again. :meth:`close` writes the summary (schemas, channels, statistics, chunk and message
    indexes) and the footer: the same layout ``ros2 bag record`` writes with MCAP storage, read by
    rosbags, ``mcap`` + ``mcap-ros2-support`` and ``ros2 bag``.

    ``metadata.yaml`` is written atomically at open, whenever a topic is added, at least every
    ``refresh_s`` seconds and at close; it carries ``custom_data`` (``lfd.state`` = ``recording``
    until closed, plus what the writer was told). Timestamps must not decrease (a cut file is read
    in file order); a decreasing one raises :class:`DataError`.
    """

    def __init__(self, path: str | os.PathLike, custom_data: dict[str, str] | None = None,
                 refresh_s: float = 1.0, compress: bool = True, chunk_s: float = CHUNK_SECONDS,
                 chunk_bytes: int = CHUNK_BYTES, durable: bool = True, journal: bool = True) -> None:
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data")
        self.custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.journal = bool(journal)
        if self.journal:
            self.custom[STATE_KEY] = STATE_RECORDING
        self.refresh_s = float(refresh_s)
        self.compress = bool(compress)
        self.chunk_s, self.chunk_bytes, self.durable = float(chunk_s), int(chunk_bytes), bool(durable)
        self._fh = None
        self._mcap = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._position: dict[tuple[str, str], int] = {}   # (topic, type) -> index in _topics/_counts
        self._topics: list[dict] = []
        self._counts: list[int] = []
        self._start_ns = 2**63 - 1
        self._last_ns = 0
        self._chunk_first_ns: int | None = None   # message time of the first message not yet on disk
        self._last_flush = 0.0
        self._last_refresh = 0.0
        self.message_count = 0
        self.chunks_flushed = 0

    @property
    def mcap_path(self) -> pathlib.Path:
        return self.path / f"{self.path.name}.mcap"

    # -- life cycle -------------------------------------------------------------------------
    def __enter__(self) -> "JournalBagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> "JournalBagWriter":
        from mcap.writer import CompressionType, Writer

        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise DataError(f"bag {self.path} exists already; lfd never overwrites recorded data") from None
        except OSError as exc:
            raise DataError(f"cannot create bag folder {self.path}: {exc.strerror or exc}") from exc
        try:
            self._fh = open(self.mcap_path, "xb")
            self._mcap = Writer(self._fh, chunk_size=self.chunk_bytes,
                                compression=CompressionType.ZSTD if self.compress else CompressionType.NONE)
            self._mcap.start(profile="ros2", library="lfd_data.bags (mcap)")
            self._sync()
        except OSError as exc:
            raise DataError(f"cannot write bag {self.path}: {exc.strerror or exc}") from exc
        self._last_flush = time.monotonic()
        if self.journal:
            self.refresh_metadata()
        return self

    def _sync(self) -> None:
        self._fh.flush()
        if self.durable:
            os.fsync(self._fh.fileno())

    def flush(self) -> None:
        """Close the chunk in progress and put everything written so far on disk."""
        if self._mcap is None:
            return
        try:
            if self._chunk_first_ns is not None:
                self._mcap.flush()   # mcap: finishes the chunk in progress (with its message indexes)
                self.chunks_flushed += 1
            self._sync()
        except OSError as exc:
            raise DataError(f"cannot write bag {self.path}: {exc.strerror or exc}") from exc
        self._chunk_first_ns = None
        self._last_flush = time.monotonic()

    def close(self, finalize: bool = True, compress: bool = True, mark_complete: bool = True) -> pathlib.Path:
        """Write the summary and footer (an indexed, complete bag) and mark it complete.

        ``mark_complete=False`` (or ``finalize=False``) only flushes the last chunk and closes the
        file, leaving ``lfd.state`` at ``recording`` (a recording cut short: ``lfd bag repair``
        completes it). ``compress`` is kept for callers of the earlier journal; the chunks were
        compressed (or not) as they were written.
        """
        if self._mcap is None:
            return self.path
        try:
            if finalize and mark_complete:
                self._mcap.add_metadata("rosbag2", {"serialized_metadata": ""})
                self._mcap.finish()
                self._chunk_first_ns = None
                self._sync()
            else:
                self.flush()
        finally:
            fh, self._fh, self._mcap = self._fh, None, None
            fh.close()
        if finalize and mark_complete and self.journal:
            self.custom[STATE_KEY] = STATE_COMPLETE
        self.refresh_metadata()
        return self.path

    # -- writing ----------------------------------------------------------------------------
    def _channel(self, topic: str, msgtype: str) -> int:
        key = (topic, msgtype)
        if key in self._channels:
            return self._channels[key]
        store = typestore()
        if msgtype not in self._schemas:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", msgdef.encode())
        type_hash = store.hash_rihs01(msgtype)
        cid = self._mcap.register_channel(topic, "cdr", self._schemas[msgtype],
                                          metadata={"offered_qos_profiles": "", "topic_type_hash": type_hash})
        self._channels[key] = cid
        self._position[key] = len(self._topics)
        self._topics.append({"name": topic, "type": msgtype, "hash": type_hash})
        self._counts.append(0)
        if self.journal:
            self.refresh_metadata()  # a reader of metadata.yaml sees the topic at once
        return cid

    def write_raw(self, topic: str, msgtype: str, data: bytes, timestamp_ns: int) -> None:
        """Append one CDR-serialised message of type ``msgtype`` (as stored in a bag)."""
        if self._mcap is None:
            raise DataError(f"bag {self.path} is not open for writing")
        t = int(timestamp_ns)
        if t < self._last_ns:
            raise DataError(f"bag {self.path}: timestamp {t} on {topic} is before the previous one ({self._last_ns})")
        if t < 0 or t >= 2**63:
            raise DataError(f"bag {self.path}: timestamp {t} on {topic} is out of range")
        try:
            cid = self._channel(topic, msgtype)
            if self._chunk_first_ns is not None and t - self._chunk_first_ns >= self.chunk_s * 1e9:
                self.flush()   # this message would make the chunk span more than chunk_s
            pos = self._position[(topic, msgtype)]
            self._mcap.add_message(cid, log_time=t, data=bytes(data), publish_time=t,
                                   sequence=self._counts[pos] & 0xFFFFFFFF)
        except OSError as exc:
            raise DataError(f"cannot write bag {self.path}: {exc.strerror or exc}") from exc
        self._counts[pos] += 1
        self.message_count += 1
        self._start_ns = min(self._start_ns, t)
        self._last_ns = t
        if self._chunk_first_ns is None:
            self._chunk_first_ns = t
        now = time.monotonic()
        if now - self._last_flush >= self.chunk_s:
            self.flush()
        if self.journal and now - self._last_refresh >= self.refresh_s:
            self.refresh_metadata()

    def write(self, topic: str, msg: Any, timestamp_ns: int) -> None:
        """Append one message (rclpy or rosbags object)."""
        obj = msg if hasattr(msg, "__msgtype__") else rclpy_to_rosbags(msg)
        self.write_raw(topic, obj.__msgtype__, typestore().serialize_cdr(obj, obj.__msgtype__), timestamp_ns)

    def write_demonstration(self, demo: Demonstration, timestamp_ns: int | None = None) -> None:
        from lfd_data.conversions import demonstration_to_msg

        demo.validate()
        stamp = demo.start_ns + int(round(demo.times[-1] * 1e9)) if timestamp_ns is None else int(timestamp_ns)
        self.write(DEMONSTRATION_TOPIC, demonstration_to_msg(demo), max(stamp, self._last_ns))

    def set_custom(self, key: str, value: str) -> None:
        self.custom[str(key)] = str(value)
        if self._mcap is not None and self.journal:
            self.refresh_metadata()

    def refresh_metadata(self) -> None:
        """Rewrite metadata.yaml atomically (what is in it counts every message written so far)."""
        _write_yaml_atomically(self.path / "metadata.yaml",
                               _metadata_dict(self._topics, self._counts, self._start_ns, self._last_ns,
                                              self.mcap_path.name, self.custom))
        self._last_refresh = time.monotonic()


class BagWriter(JournalBagWriter):
    """Write a new bag in one go (same file layout as :class:`JournalBagWriter`: chunks of at most
    :data:`CHUNK_SECONDS`, indexed; optional zstd); refuses to touch an existing path. No
    ``lfd.state`` and no fsync per chunk (the file is synced when closed).

    >>> with BagWriter(path) as bag:
    ...     bag.write("/joint_states", joint_state_msg, t_ns)
    ...     bag.write_demonstration(demo)
    """

    def __init__(self, path: str | os.PathLike, compress: bool = False,
                 custom_data: dict[str, str] | None = None) -> None:
        super().__init__(path, custom_data=custom_data, compress=compress, durable=False, journal=False)

    def close(self, finalize: bool = True, compress: bool = True, mark_complete: bool = True) -> pathlib.Path:
        if self._mcap is not None:
            self.durable = True   # the closing sync
        return super().close()


def write_demonstration_bag(path: str | os.PathLike, demo: Demonstration,
                            raw: Iterable[tuple[str, Any, int]] = ()) -> pathlib.Path:
    """Write ``demo`` (and raw ``(topic, msg, t_ns)`` messages) to a new bag at ``path``."""
    with BagWriter(path) as bag:
        for topic, msg, t_ns in raw:
            bag.write(topic, msg, t_ns)
        bag.write_demonstration(demo)
    return pathlib.Path(path)


def bag_custom_data(path: str | os.PathLike) -> dict[str, str]:
    """``custom_data`` of a bag's metadata.yaml (empty if none)."""
    p = pathlib.Path(path) / "metadata.yaml"
    try:
        info = yaml.safe_load(p.read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read {p}: {exc}") from exc
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def mark_interrupted(path: str | os.PathLike, reason: str) -> None:
    """Mark a closed bag ``lfd.interrupted`` (``reason``: why its demonstration ends early, e.g.
    its recording command was stopped during the teacher's run); ``lfd bag check`` then fails it.
    Only ``custom_data`` of metadata.yaml changes (written atomically); an earlier reason is kept
    in front. Refused for a bag still being recorded (its writer rewrites metadata.yaml)."""
    p = pathlib.Path(path) / "metadata.yaml"
    try:
        data = yaml.safe_load(p.read_text())
        info = data["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read {p}: {exc}") from exc
    custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    if custom.get(STATE_KEY) == STATE_RECORDING:
        raise DataError(f"bag {path} is still being recorded (lfd.state: recording); not marking it")
    earlier = custom.get(INTERRUPTED_KEY)
    custom[INTERRUPTED_KEY] = f"{earlier}; {reason}" if earlier and reason not in earlier else (earlier or str(reason))
    info["custom_data"] = custom
    _write_yaml_atomically(p, data)


def _mcap_files(path: pathlib.Path) -> list[pathlib.Path]:
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise DataError(f"bag {path} holds no .mcap file")
    return files


def scan_mcap(file: str | os.PathLike) -> tuple[list[tuple[str, str, int, bytes]], bool]:
    """Read every message of an MCAP file record by record (mcap's stream reader), tolerating a
    damaged or missing end.

    Returns ``([(topic, msgtype, timestamp_ns, cdr_bytes), ...], complete)``: ``complete`` is
    True only when the file ends with a footer and the closing magic. A file cut inside a chunk
    (or a chunk whose CRC does not match) yields the messages of every chunk before it.
    """
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    with open(file, "rb") as fh:
        if fh.read(8) != _MCAP_MAGIC:
            raise DataError(f"{file} is not an MCAP file (bad magic)")
        fh.seek(0)
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        out: list[tuple[str, str, int, bytes]] = []
        complete = False
        try:
            for rec in StreamReader(fh, validate_crcs=True, record_size_limit=2**31).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    out.append((channels[rec.channel_id][0], channels[rec.channel_id][1], rec.log_time, bytes(rec.data)))
                elif isinstance(rec, Footer):
                    complete = True
        except Exception:  # noqa: BLE001 - a cut or damaged record ends the readable part
            complete = False
    return out, complete


def _rewrite(src_msgs: list[tuple[str, str, int, bytes]], target: pathlib.Path, custom: dict[str, str],
             compress: bool, extra: Iterable[tuple[str, Any, int]] = ()) -> pathlib.Path:
    """Write ``src_msgs`` (+ ``extra`` objects) as a new complete bag folder ``target``."""
    w = JournalBagWriter(target, custom_data=custom, compress=compress, refresh_s=1e9, durable=False)
    w.custom = dict(custom)
    w.open()
    try:
        last = 0
        for topic, msgtype, t, raw in src_msgs:
            last = max(int(t), last)
            w.write_raw(topic, msgtype, raw, last)
        for topic, msg, t in extra:
            last = max(int(t), last)
            w.write(topic, msg, last)
    finally:
        w.durable = True
        w.close()
    w.custom = dict(custom)
    w.refresh_metadata()
    return target


def rebuild_metadata(path: str | os.PathLike, custom_data: dict[str, str] | None = None) -> dict:
    """Recompute a bag's metadata.yaml from its .mcap (``lfd bag repair``).

    If the .mcap is not complete (cut inside a chunk, or left without its summary by a crash), the
    messages of its complete chunks are rewritten as a complete bag (the original is kept beside
    it as ``<name>.mcap.damaged``). Returns a summary dict (topics, counts, complete, recovered).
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
        _rewrite(sorted(msgs, key=lambda m: m[2]), tmp_dir, custom, compress=True)
        os.replace(f, damaged)
        os.replace(tmp_dir / f"{tmp_dir.name}.mcap", f)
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
    """Rewrite a complete bag in place in lfd's layout (chunks of at most :data:`CHUNK_SECONDS`,
    indexed, zstd chunks with ``compress``).

    Every message is kept byte for byte (same topics, types, timestamps and CDR data, in file
    order); ``extra`` ``(topic, msg, t_ns)`` messages (rclpy or rosbags objects) are appended and
    ``custom_data`` entries updated. Other files in the bag folder are left alone. The new .mcap
    is built beside the bag and moved over the old one with an atomic rename, then metadata.yaml
    is replaced atomically, so a crash at any point leaves a readable bag.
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
    _rewrite(msgs, tmp_dir, custom, compress=compress, extra=extra)
    target = p / f"{p.name}.mcap"
    os.replace(tmp_dir / f"{tmp_dir.name}.mcap", target)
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


def _unfinished_mcap(path: pathlib.Path) -> pathlib.Path | None:
    """The .mcap of a bag whose recording never closed (no footer), else None."""
    try:
        if bag_custom_data(path).get(STATE_KEY) != STATE_RECORDING:
            return None
        files = _mcap_files(path)
    except DataError:
        return None
    if len(files) != 1:
        return None
    with open(files[0], "rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() >= 8:
            fh.seek(-8, os.SEEK_END)
            if fh.read(8) == _MCAP_MAGIC and fh.tell() > 16:
                return None
    return files[0]


def iter_messages(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, timestamp_ns, rosbags message object)`` in time order.

    A bag still being recorded, or whose recorder died (``lfd.state: recording`` and no footer
    yet), is read record by record up to its last complete chunk (:func:`scan_mcap`).
    """
    unfinished = _unfinished_mcap(pathlib.Path(path))
    if unfinished is not None:
        store = typestore()
        wanted = set(topics) if topics is not None else None
        msgs, _ = scan_mcap(unfinished)
        for topic, msgtype, t_ns, raw in sorted(msgs, key=lambda m: m[2]):
            if wanted is None or topic in wanted:
                try:
                    obj = store.deserialize_cdr(raw, msgtype)
                except Exception as exc:
                    raise DataError(f"bag {path}: cannot decode a {msgtype} message on {topic}: {exc}") from exc
                yield topic, t_ns, obj
        return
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
