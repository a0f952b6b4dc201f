"""``demo_recorder_node``: records demonstrations into crash-safe rosbag2 MCAP bags (thesis Ch. 5.3.1).

Subscribes ``/joint_states`` (sensor_msgs/JointState), ``/fiducials`` (lfd_msgs/ObjectPoseArray)
and ``/lfd/active_arm`` (std_msgs/UInt8). Services:

- ``/lfd/start_recording`` (lfd_msgs/srv/StartRecording): refused (``success=False`` and why)
  while a recording runs, before any joint state arrived, or until every required object (the
  request's ``required_objects``, else the ``required_objects`` parameter) has been seen on
  ``/fiducials``; refused too if the bag exists (never overwritten) or the demo id was used.
  Opens a :class:`lfd_data.bags.JournalBagWriter` and writes, as they arrive, every raw
  ``/joint_states`` message sent after the call (and the latest one sent before it: the
  demonstration's first step), every ``/fiducials`` and ``/lfd/active_arm`` message (plus, first, the latest
  ``/fiducials`` sighting of each object from before the start, which the demonstration uses
  until the object is seen again): a crash of this process leaves a readable bag (every chunk
  but the last, at most ``CHUNK_SECONDS`` = 1 s of recording, is on disk) that ``lfd bag repair``
  completes. The answer carries a random ``recording_token``, this caller's alone: the
  status topic (below) carries only its SHA-256, and the sim bridge refuses a ``/lfd/run_teacher``
  during the recording that does not carry the token (:func:`lfd_data.checks.check_recording_owner`),
  so a second client cannot move the robot under someone else's demonstration.
- ``/lfd/stop_recording`` (lfd_msgs/srv/StopRecording): refused, the recording going on, unless
  the request carries the recording's token (as ``/lfd/run_teacher``), so a second client cannot
  end someone else's demonstration either. Then takes the messages the robot sent before
  the call that are still queued (until a joint state, and a ``/fiducials`` message, sent later
  arrives, or none sent before the call arrived for 3 s, resp. 1 s), then builds the
  processed demonstration with
  :func:`lfd_sim_bridge.recording.build_demonstration` (FK of both arms, resampled to
  ``rate_hz``, smoothed with ``smoothing``, last observed object poses, active arm and its
  switches), appends it on ``/lfd/demonstration`` (lfd_msgs/Demonstration), and closes the bag
  (indexed, zstd-compressed). The answer warns when joint states were missing for longer than a
  step (a robot or network that could not keep up); a failed build keeps the raw bag.

Time: everything is stamped in the robot's clock, taken from the messages themselves (joint
state and fiducial header stamps: sim time with the sim bridge); bag time = header stamp, and
for the header-less ``/lfd/active_arm`` the stamp of the latest joint state sent before it.
The recording spans the latest joint state *sent* before the start call to the latest one sent
before the stop call (told apart by the DDS source timestamps), not the latest one this process
happened to have taken from its queue: a recorder that lags behind the robot (a loaded machine)
still records exactly the demonstration, it only answers the stop later.

Parameters: ``bag_dir`` (where generated bag paths go), ``rate_hz`` (10), ``smoothing``
("savgol" | "moving_average" | "none"), ``required_objects`` (string list),
``raw_joint_state_hz`` (0 = record every raw joint state; else at most this rate, to keep
bags small; the demonstration is always built from every joint state received),
``max_sighting_age`` (s of robot time; 0 = any: an object whose latest sighting is older than
this, e.g. from before a scene reset, counts as not seen), ``joint_state_timeout`` (3 s; 0 = off).

Faults: a recording is interrupted when no joint state arrives for ``joint_state_timeout`` and no
publisher of ``/joint_states`` is left in the graph (the robot driver died), or for ``HUNG_FACTOR``
times as long with the publisher still there (a hung driver; a simulator that pauses while it
plans is not one), or when a bag write fails (a full disk): the recorder writes nothing more, keeps
what is on disk, marks the bag ``lfd.interrupted`` (``lfd bag check`` fails it), says so at once
on ``/lfd/recorder/status`` (std_msgs/String, JSON, latched: idle / recording / the fault), and
``/lfd/stop_recording`` answers success=False with the reason. A required object that is missing
is named as not detected, last seen some time ago, or detected and rejected by the bridge
(``/fiducials/rejected``, with its reprojection error).

Orphaned recordings: a recording's owner shows it is there by holding a publisher on
:func:`lfd_data.checks.recording_owner_topic` (``/lfd/recorder/owner_<16 hex digits of the
token's SHA-256>``; ``lfd record`` does). Once the recorder has seen that publisher, a recording
whose owner has had none for ``owner_timeout`` s (2; 0 = off) -- its process died or was
SIGKILLed, and its node left the graph, which DDS notices when the node's lease runs out: measured
23 s from a SIGKILL of ``lfd record`` to the closed bag with Fast DDS's defaults -- is
closed by the recorder itself, as a stop would close it (everything sent until then is drained,
the demonstration is built and written), marked ``lfd.interrupted`` with the reason (``lfd bag
check`` fails it), and said in the log. Nothing recorded is lost and no token is needed, since
nobody holds it any more. For a recording whose owner never showed itself (an older client), an
operator calls ``/lfd/recorder/close_orphaned`` (std_srvs/Trigger): the same close, marked as
closed by an operator; refused while the owner's publisher is in the graph (the owner stops it).
"""
from __future__ import annotations

import bisect
import collections
import json
import pathlib
import re
import sys
import threading
import time

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8

from lfd_data import DataError, bags
from lfd_data.conversions import time_from_msg
from lfd_data.node_runner import PARAMETER_ERRORS, spin_node
from lfd_msgs.msg import ObjectPoseArray
from lfd_msgs.srv import StartRecording, StopRecording
from lfd_sim_bridge import recording as rec


STATUS_TOPIC = "/lfd/recorder/status"   # std_msgs/String, JSON: {"state": "idle"|"recording", "demo_id", "bag_path", "token_sha256", "owner", "fault", "closing"}
OWNER_TIMEOUT_S = 2.0   # a recording whose owner left the graph this long ago is closed (parameter owner_timeout)
HUNG_FACTOR = 10.0   # joint states silent this many joint_state_timeouts with their publisher still there: hung
DRAIN_IDLE_S = 3.0   # stop: give up draining when no joint state sent before the call arrived for this long
FIDUCIAL_DRAIN_IDLE_S = 1.0   # the same for /fiducials (5-10 Hz; a robot may send none when it sees nothing)


class DemoRecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("demo_recorder")
        self.bag_dir = pathlib.Path(self.declare_parameter("bag_dir", "recordings").value).expanduser()
        self.rate_hz = float(self.declare_parameter("rate_hz", 10.0).value)
        self.smoothing = str(self.declare_parameter("smoothing", "savgol").value)
        self.required_objects = [str(x) for x in self.declare_parameter("required_objects", [""]).value if x]
        self.raw_joint_state_hz = float(self.declare_parameter("raw_joint_state_hz", 0.0).value)
        self.max_sighting_age = float(self.declare_parameter("max_sighting_age", 0.0).value)
        # a recording whose robot sends no joint state for this long is interrupted (the driver died)
        self.joint_state_timeout = float(self.declare_parameter("joint_state_timeout", 3.0).value)
        # a recording whose owner (its publisher on the owner topic) left the graph this long ago is closed
        self.owner_timeout = float(self.declare_parameter("owner_timeout", OWNER_TIMEOUT_S).value)
        if not self.rate_hz > 0:
            raise DataError(f"parameter rate_hz must be positive, got {self.rate_hz}")
        if self.smoothing not in rec.SMOOTHING_METHODS:
            raise DataError(f"parameter smoothing={self.smoothing!r}; expected one of {rec.SMOOTHING_METHODS}")
        self.kinematics = rec.pr2_recorder_kinematics()

        self._lock = threading.Lock()
        self._latest_js_ns: int | None = None
        self._latest_js_msg: JointState | None = None
        self._sightings: dict[str, tuple[int, object]] = {}   # object id -> (stamp, ObjectPose) before/while recording
        self._writer: bags.JournalBagWriter | None = None
        self._session: dict | None = None
        self._used_ids: set[str] = set()
        self._last_bag_ns = 0
        self._last_raw_js_ns = -(2**62)
        self._js_sent: collections.deque = collections.deque(maxlen=2000)  # (source wall ns, stamp) of recent joint states

        topics = MutuallyExclusiveCallbackGroup()
        services = MutuallyExclusiveCallbackGroup()
        # reliable, deep (200 s of joint states at 50 Hz): nothing is lost while this process lags
        qos = QoSProfile(depth=10000)
        self.create_subscription(JointState, "/joint_states", self._on_joint_state, qos, callback_group=topics)
        self.create_subscription(ObjectPoseArray, "/fiducials", self._on_fiducials, qos, callback_group=topics)
        self._rejections: dict[str, tuple[int, float]] = {}   # object id -> (stamp, reprojection error px) of its last drop
        self.create_subscription(ObjectPoseArray, "/fiducials/rejected", self._on_rejected, 10, callback_group=topics)
        self.create_subscription(UInt8, "/lfd/active_arm", self._on_active_arm, qos, callback_group=topics)
        self.create_service(StartRecording, "/lfd/start_recording", self._start, callback_group=services)
        self.create_service(StopRecording, "/lfd/stop_recording", self._stop, callback_group=services)
        from std_srvs.srv import Trigger

        self.create_service(Trigger, "/lfd/recorder/close_orphaned", self._close_orphaned, callback_group=services)
        # what the recorder is doing, latched: idle / recording (demo id, bag) / the fault that interrupted it
        self._status_pub = self.create_publisher(String, STATUS_TOPIC, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._publish_status()
        self.create_timer(0.5, self._watch_robot, callback_group=topics)
        self.get_logger().info(f"demo recorder ready: bags under {self.bag_dir}, {self.rate_hz:g} Hz, smoothing {self.smoothing}")

    # -- faults -----------------------------------------------------------------------------
    def _publish_status(self) -> None:
        s = self._session
        state = {"state": "idle"} if s is None else {"state": "recording", "demo_id": s["demo_id"], "bag_path": str(s["path"]),
                                                     "token_sha256": s["token_sha256"]}
        for key in ("owner", "fault", "closing"):   # (owner: its node(s); closing: being closed without it, why)
            if s is not None and s.get(key):
                state[key] = s[key]
        self._status_pub.publish(String(data=json.dumps(state)))

    def _fault(self, reason: str) -> None:
        """Interrupt the recording (lock held): keep what is on disk, mark the bag, stop writing,
        and say so at once (log, STATUS_TOPIC); /lfd/stop_recording then answers success=False."""
        s = self._session
        if s is None or s.get("fault"):
            return
        s["fault"] = reason
        for step in (lambda: self._writer.set_custom(bags.INTERRUPTED_KEY, reason), self._writer.flush):
            try:
                step()
            except (DataError, OSError):
                pass   # e.g. the disk is full: metadata.yaml keeps its last state, `lfd bag repair` rebuilds it
        self.get_logger().error(f"recording {s['demo_id']!r} interrupted: {reason}; what was recorded is kept in {s['path']}")
        self._publish_status()

    def _owner_nodes(self, session: dict) -> list[str]:
        """The nodes holding a publisher on the recording's owner topic (its owner, while it lives)."""
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_publishers_info_by_topic(session["owner_topic"]))

    def _watch_owner(self, s: dict) -> None:
        """Close the recording (lock held) once its owner, seen before, has been gone for owner_timeout."""
        if self.owner_timeout <= 0:
            return
        owners = self._owner_nodes(s)
        now = time.monotonic()
        if owners:
            if s.get("owner") != ", ".join(owners):
                self.get_logger().info(f"recording {s['demo_id']!r}: its owner is {', '.join(owners)}")
                s["owner"] = ", ".join(owners)
                self._publish_status()
            s["owner_mono"] = now
            return
        if s.get("owner") and now - s["owner_mono"] >= self.owner_timeout:
            self._close_unowned(s, f"its owner ({s['owner']}) left the graph without stopping it (its process "
                                   f"ended); closed by the recorder {now - s['owner_mono']:.0f} s after that")

    def _close_unowned(self, s: dict, reason: str, done: Future | None = None) -> None:
        """Stop the recording ``s`` (lock held) with nobody's token: drain, build and close it as
        /lfd/stop_recording would (in a thread; the executor goes on taking the messages), marked
        ``lfd.interrupted``; ``done`` gets the StopRecording answer."""
        self._claim_stop(s)
        s["closing"] = reason
        self.get_logger().error(f"recording {s['demo_id']!r}: {reason}; closing it (marked interrupted)")
        self._publish_status()

        def work() -> None:
            try:
                result = self._finish_recording(s, StopRecording.Response(), interrupted=reason)
            except BaseException as exc:  # noqa: BLE001 (logged by the executor, or here)
                if done is None:
                    self.get_logger().error(f"closing recording {s['demo_id']!r} failed: {exc!r}")
                    return
                done.set_exception(exc)
                return
            if done is not None:
                done.set_result(result)

        threading.Thread(target=work, name="close_recording", daemon=True).start()

    async def _close_orphaned(self, request, response):
        """/lfd/recorder/close_orphaned (std_srvs/Trigger): an operator closes a recording whose owner
        is gone (refused while its owner's publisher is in the graph: that owner stops it)."""
        done = Future(executor=self.executor)
        done.add_done_callback(lambda _: None)   # its scheduling wakes the executor to resume this
        with self._lock:
            s = self._session
            if s is None:
                response.success, response.message = False, "not recording"
                return response
            if s.get("stop_wall_ns") is not None:
                response.success, response.message = False, f"already stopping {s['demo_id']!r}"
                return response
            owners = self._owner_nodes(s)
            if owners:
                response.success = False
                response.message = (f"recording {s['demo_id']!r} is not orphaned: its owner {', '.join(owners)} is in the "
                                    f"graph (it stops the recording with its token)")
                return response
            why = (f"its owner ({s['owner']}) left the graph" if s.get("owner") else "its owner never showed itself on "
                   f"{s['owner_topic']}")
            self._close_unowned(s, f"closed by an operator (/lfd/recorder/close_orphaned): {why}", done)
        stopped = await done
        response.success, response.message = stopped.success, stopped.message
        return response

    def _watch_robot(self) -> None:
        with self._lock:
            s = self._session
            if s is None or s.get("fault") or s.get("stop_wall_ns") is not None:
                return
            self._watch_owner(s)
            if s.get("stop_wall_ns") is not None or self.joint_state_timeout <= 0:
                return
            # over the limit on two ticks in a row: the joint states queued for this (one-threaded)
            # process between the ticks have been taken, so a recorder that lagged is not mistaken
            # for a robot that went silent
            # A simulator may pause its joint states while it plans (sim time stands still): silence
            # alone counts only when it lasts HUNG_FACTOR x the timeout; with no publisher of
            # /joint_states left in the graph (the driver's process is gone) the timeout suffices.
            silent = time.monotonic() - s["last_js_mono"]
            gone = silent > self.joint_state_timeout and self.count_publishers("/joint_states") == 0
            if not (gone or silent > HUNG_FACTOR * self.joint_state_timeout):
                s["silent_ticks"] = 0
                return
            s["silent_ticks"] = s.get("silent_ticks", 0) + 1
            if s["silent_ticks"] >= 2:
                self._fault(f"no /joint_states for {silent:.0f} s and no publisher of them left: the robot driver "
                            f"(sim_bridge_node) is gone" if gone else
                            f"no /joint_states for {silent:.0f} s: the robot driver (sim_bridge_node) stopped publishing")

    # -- raw topics -------------------------------------------------------------------------
    def _bag_write(self, topic: str, msg, t_ns: int) -> int:
        """Write to the open bag now (bag time never decreases); returns the bag time used.
        The first failure (a full disk) interrupts the recording (:meth:`_fault`); nothing more is written."""
        t = max(int(t_ns), self._last_bag_ns)
        if self._session is not None and self._session.get("fault"):
            return t
        try:
            self._writer.write(topic, msg, t)
            self._last_bag_ns = t
        except (DataError, OSError) as exc:
            self._fault(f"cannot write {topic} to {self._writer.path}: {exc}")
        return t

    def _after_stop(self, info, joint_state: bool = False) -> bool:
        """True for a message sent after /lfd/stop_recording was called (it belongs to no demo).

        The first such joint state ends the drain: every joint state sent before it (same
        topic, in order) has been taken. Other topics arrive in their own order and do not.
        """
        stop = self._session.get("stop_wall_ns")
        if stop is None:
            return False
        if info.get("source_timestamp", 0) > stop:
            if joint_state:
                self._session["drained"].set()
            return True
        return False

    def _before_start(self, info) -> bool:
        """True for a message sent before /lfd/start_recording was called (still queued here)."""
        return info.get("source_timestamp", 0) <= self._session["start_wall_ns"]

    def _robot_time_at(self, wall_ns: int) -> int | None:
        """Stamp of the latest joint state sent at or before ``wall_ns`` (None: none taken yet)."""
        i = bisect.bisect_right(self._js_sent, (wall_ns, 2**63))
        return self._js_sent[i - 1][1] if i else None

    def _flush_arm_events(self, upto_wall_ns: int) -> None:
        pending = self._session["pending_arms"]
        while pending and pending[0][0] <= upto_wall_ns:
            sent, msg = pending.pop(0)
            t = self._robot_time_at(sent)
            t = self._bag_write("/lfd/active_arm", msg, t if t is not None else self._session["start_ns"])
            self._session["arms"].append(t, int(msg.data))

    def _on_joint_state(self, msg: JointState, info) -> None:
        t = time_from_msg(msg.header.stamp)
        sent = int(info.get("source_timestamp", 0))
        with self._lock:
            if self._session is not None and self._after_stop(info, joint_state=True):
                return
            self._latest_js_ns, self._latest_js_msg = t, msg
            if not self._js_sent or sent >= self._js_sent[-1][0]:
                self._js_sent.append((sent, t))
            if self._session is None:
                return
            self._session["last_js_mono"] = time.monotonic()
            if self._before_start(info):
                # sent before the start call: the recording starts at this robot time, and this
                # joint state is the first one of the demonstration if one sent later follows
                if t >= self._session["start_ns"]:
                    self._session["start_ns"], self._session["anchor"] = t, msg
                return
            if not self._session["started"]:
                self._session["started"] = True
                self._writer.set_custom("lfd.start_ns", str(self._session["start_ns"]))
                anchor = self._session["anchor"]
                if anchor is not None:
                    try:
                        self._session["joints"].append(self._session["start_ns"], anchor.name, anchor.position)
                        self._last_raw_js_ns = self._session["start_ns"]
                        self._bag_write("/joint_states", anchor, self._session["start_ns"])
                    except DataError as exc:
                        self.get_logger().warning(f"ignoring a joint state: {exc}", throttle_duration_sec=5.0)
            try:
                self._session["joints"].append(t, msg.name, msg.position)
            except DataError as exc:
                self.get_logger().warning(f"ignoring a joint state: {exc}", throttle_duration_sec=5.0)
                return
            if self.raw_joint_state_hz <= 0 or t - self._last_raw_js_ns >= 1e9 / self.raw_joint_state_hz - 1e5:
                self._last_raw_js_ns = t
                self._bag_write("/joint_states", msg, t)
            self._flush_arm_events(sent)

    def _on_fiducials(self, msg: ObjectPoseArray, info) -> None:
        t = time_from_msg(msg.header.stamp)
        with self._lock:
            for o in msg.objects:
                self._sightings[o.object_id] = (t, o)
            if self._session is None:
                return
            if self._session.get("stop_wall_ns") is not None and info.get("source_timestamp", 0) > self._session["stop_wall_ns"]:
                self._session["fiducials_drained"].set()
                return
            self._session["last_fid_mono"] = time.monotonic()
            for o in msg.objects:
                p = o.pose.pose
                self._session["fiducials"].append(t, o.object_id, o.marker_id, [
                    p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w])
            # Bag time: the header stamp, but not ahead of the joint states taken so far (this
            # queue may run ahead of theirs), so that bag time stays the robot time of the joint
            # states, which times the active-arm events.
            self._bag_write("/fiducials", msg, min(t, self._latest_js_ns) if self._latest_js_ns is not None else t)

    def _on_rejected(self, msg: ObjectPoseArray) -> None:
        t = time_from_msg(msg.header.stamp)
        with self._lock:
            for o in msg.objects:
                self._rejections[o.object_id] = (t, float(o.reprojection_error))

    def _why_missing(self, oid: str) -> str:
        """Why a required object does not count as seen (lock held)."""
        seen = self._sightings.get(oid)
        dropped = self._rejections.get(oid)
        if dropped is not None and (seen is None or dropped[0] >= seen[0]):
            return (f"{oid}: detected but rejected by the bridge, reprojection error {dropped[1]:.2f} px "
                    f"over its fiducial_max_reprojection_error")
        if seen is not None:
            return f"{oid}: last seen {(self._latest_js_ns - seen[0]) * 1e-9:.1f} s ago"
        return f"{oid}: not detected"

    def _on_active_arm(self, msg: UInt8, info) -> None:
        with self._lock:
            if self._session is None or self._after_stop(info) or self._before_start(info):
                return
            if msg.data not in (0, 1):
                self.get_logger().warning(f"ignoring active arm {msg.data} (expected 0=left or 1=right)")
                return
            # The event's time is the stamp of the latest joint state sent before it, written as
            # its bag time (the header-less message is re-read that way); the joint states may
            # still be queued here, so the event waits for the first joint state sent after it.
            self._session["pending_arms"].append((int(info.get("source_timestamp", 0)), msg))
            if self._js_sent and self._js_sent[-1][0] >= self._session["pending_arms"][-1][0]:
                self._flush_arm_events(self._js_sent[-1][0])

    # -- services ---------------------------------------------------------------------------
    def _new_demo_id(self, task: str) -> str:
        base = re.sub(r"[^A-Za-z0-9_]+", "_", task or "demo").strip("_") or "demo"
        stamp = time.strftime("%Y%m%d_%H%M%S")
        k = 1
        while True:
            cand = f"{base}_{stamp}_{k:02d}"
            if cand not in self._used_ids and not (self.bag_dir / cand).exists():
                return cand
            k += 1

    def _start(self, request: StartRecording.Request, response: StartRecording.Response):
        with self._lock:
            response.success = False
            try:   # names that become paths, checked first: a safe demo id, no '..' in an explicit bag path
                from lfd_data.checks import check_name, check_path

                if request.demo_id:
                    check_name(request.demo_id, "demo_id")
                if request.bag_path:
                    check_path(request.bag_path, "bag_path", name_last=True)
            except DataError as exc:
                response.message = str(exc)
                return response
            if self._session is not None:
                response.message = f"already recording {self._session['demo_id']!r} into {self._writer.path}; stop it first"
                return response
            if self._latest_js_ns is None:
                response.message = "no /joint_states received yet; is the robot (sim_bridge_node) running?"
                return response
            if request.active_arm not in (0, 1):
                response.message = f"active_arm must be 0 (left) or 1 (right), got {request.active_arm}"
                return response
            required = [o for o in request.required_objects if o] or self.required_objects
            too_old = lambda o: (self.max_sighting_age > 0  # noqa: E731
                                 and self._latest_js_ns - self._sightings[o][0] > self.max_sighting_age * 1e9)
            missing = [o for o in required if o not in self._sightings or too_old(o)]
            if missing:
                response.message = (f"not starting: task objects {missing} have not been seen on /fiducials yet"
                                    f"{f' (within {self.max_sighting_age:g} s)' if self.max_sighting_age > 0 else ''} "
                                    f"({'; '.join(self._why_missing(o) for o in missing)}; seen: {sorted(self._sightings)})")
                return response
            demo_id = request.demo_id or self._new_demo_id(request.task_name)
            if demo_id in self._used_ids:
                response.message = f"demonstration id {demo_id!r} was already recorded by this recorder"
                return response
            path = pathlib.Path(request.bag_path).expanduser() if request.bag_path else self.bag_dir / demo_id
            if path.exists():
                response.message = f"bag {path} exists already; lfd never overwrites recorded data"
                return response
            start_ns = self._latest_js_ns
            object_ids = required or sorted(self._sightings)
            custom = {"lfd.demo_id": demo_id, "lfd.task_name": request.task_name, "lfd.rate_hz": repr(self.rate_hz),
                      "lfd.smoothing": self.smoothing, "lfd.initial_arm": str(int(request.active_arm)),
                      "lfd.start_ns": str(start_ns), "lfd.is_correction": str(bool(request.is_correction)).lower(),
                      "lfd.object_ids": ",".join(object_ids)}
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                writer = bags.JournalBagWriter(path, custom_data=custom).open()
            except (DataError, OSError) as exc:
                response.message = f"cannot create bag {path}: {exc}"
                return response
            self._writer = writer
            self._last_bag_ns = 0
            self._last_raw_js_ns = -(2**62)
            from lfd_data.checks import new_recording_token, recording_owner_topic, token_digest

            token = new_recording_token()   # the caller's alone; the status topic carries its digest
            session = {"demo_id": demo_id, "task": request.task_name, "start_ns": start_ns, "object_ids": object_ids,
                       "token_sha256": token_digest(token), "owner_topic": recording_owner_topic(token_digest(token)),
                       "start_wall_ns": time.time_ns(), "started": False, "pending_arms": [], "anchor": self._latest_js_msg,
                       "last_js_mono": time.monotonic(),
                       "initial_arm": int(request.active_arm), "is_correction": bool(request.is_correction),
                       "joints": rec.JointLog(), "fiducials": rec.FiducialLog(), "arms": rec.ArmLog(), "path": path}
            # The latest sighting of every object so far goes in first (header keeps its stamp).
            for oid in object_ids:
                t, o = self._sightings[oid]
                p = o.pose.pose
                session["fiducials"].append(t, oid, o.marker_id, [p.position.x, p.position.y, p.position.z, p.orientation.x,
                                                                  p.orientation.y, p.orientation.z, p.orientation.w])
                msg = ObjectPoseArray(objects=[o])
                msg.header.frame_id = o.pose.header.frame_id or "torso"
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
                self._writer.write("/fiducials", msg, start_ns)
            self._last_bag_ns = start_ns
            self._session = session
            self._used_ids.add(demo_id)
            response.success, response.bag_path, response.recording_token = True, str(path), token
            response.message = f"recording {demo_id!r} into {path}"
            self.get_logger().info(response.message)
            self._publish_status()
            return response

    async def _stop(self, request: StopRecording.Request, response: StopRecording.Response):
        """Drain, build and close in a worker thread; the executor goes on taking the messages."""
        done = Future(executor=self.executor)
        done.add_done_callback(lambda _: None)   # its scheduling wakes the executor to resume this

        def work() -> None:
            try:
                done.set_result(self._stop_recording(request, response))
            except BaseException as exc:  # noqa: BLE001 (handed to the executor, which logs it)
                done.set_exception(exc)

        threading.Thread(target=work, name="stop_recording", daemon=True).start()
        return await done

    def _claim_stop(self, session: dict) -> None:
        """From now (lock held) the recording is being stopped: what is sent later belongs to no demo."""
        session["stop_wall_ns"] = time.time_ns()
        session["drained"] = threading.Event()
        session["fiducials_drained"] = threading.Event()

    def _stop_recording(self, request: StopRecording.Request, response: StopRecording.Response):
        with self._lock:
            session = self._session
            if session is not None:   # only the recording's caller, who holds its token, may end it
                from lfd_data.checks import check_recording_owner

                try:
                    check_recording_owner({"state": "recording", "demo_id": session["demo_id"],
                                           "token_sha256": session["token_sha256"]}, request.recording_token, "stop")
                except DataError as exc:
                    response.success, response.message = False, str(exc)
                    return response
            if session is not None and session.get("stop_wall_ns") is not None:
                response.success = False
                response.message = f"already stopping {session['demo_id']!r}; wait for that answer"
                return response
            if session is not None:
                self._claim_stop(session)
        response.success = False
        if session is None:
            response.message = "not recording"
            return response
        return self._finish_recording(session, response)

    def _finish_recording(self, session: dict, response: StopRecording.Response, interrupted: str = ""):
        """Drain, build the demonstration and close the bag of a recording being stopped
        (:meth:`_claim_stop`); ``interrupted``: why it ends without its owner (marked in the bag)."""
        # Everything the robot sent before the stop belongs to the demonstration, also what is
        # still queued: keep taking messages until a joint state sent after the stop arrives (or no
        # joint state sent before it arrived for DRAIN_IDLE_S: the robot stopped publishing).
        response.success = False
        while not session.get("fault") and not session["drained"].wait(timeout=0.2):   # (interrupted: nothing to wait for)
            with self._lock:
                idle = time.monotonic() - session["last_js_mono"]
            if idle > DRAIN_IDLE_S:
                break
        # The object poses sent before the call, queued separately, are taken too.
        while not session.get("fault") and not session["fiducials_drained"].wait(timeout=0.1):
            with self._lock:
                idle = time.monotonic() - session.get("last_fid_mono", 0.0)
            if idle > FIDUCIAL_DRAIN_IDLE_S:
                break
        with self._lock:
            self._flush_arm_events(session["stop_wall_ns"])
            writer = self._writer
            self._session, self._writer = None, None
            end_ns = self._latest_js_ns if session["started"] else session["start_ns"]
            self._publish_status()
        response.bag_path, response.demo_id = str(session["path"]), session["demo_id"]
        fault = session.get("fault")
        if fault:   # what was recorded until the fault is kept (marked lfd.interrupted); the answer says so
            response.message = self._finish_interrupted(session, writer, end_ns, fault)
            return response
        try:
            demo = rec.build_demonstration(
                session["demo_id"], session["task"], session["joints"], session["fiducials"], session["arms"],
                self.kinematics, start_ns=session["start_ns"], end_ns=end_ns, initial_arm=session["initial_arm"],
                object_ids=session["object_ids"], rate_hz=self.rate_hz, smoothing=self.smoothing,
                is_correction=session["is_correction"], source_bag=str(session["path"]))
        except DataError as exc:
            writer.set_custom("lfd.error", str(exc))
            if interrupted:
                writer.set_custom(bags.INTERRUPTED_KEY, interrupted)
            writer.close()
            response.message = f"{exc}; the raw topics are kept in {session['path']}"
            self.get_logger().error(response.message)
            return response
        try:
            writer.write_demonstration(demo, timestamp_ns=max(self._last_bag_ns, end_ns))
            if interrupted:
                writer.set_custom(bags.INTERRUPTED_KEY, interrupted)
            writer.close()
        except (DataError, OSError) as exc:
            response.message = f"cannot finish bag {session['path']}: {exc} (run `lfd bag repair {session['path']}`)"
            self.get_logger().error(response.message)
            return response
        response.success, response.num_steps = True, demo.num_steps
        response.message = (f"recorded {demo.demo_id!r}: {demo.num_steps} steps ({demo.duration:.1f} s), "
                            f"{len(demo.arm_switches)} arm switches, into {session['path']}")
        if interrupted:
            response.message += f"; marked interrupted: {interrupted}"
            self.get_logger().error(response.message)
            return response
        t_js, _ = session["joints"].arrays()
        gap = float(np.max(np.diff(t_js))) * 1e-9 if len(t_js) > 1 else 0.0
        if gap > 1.0 / self.rate_hz:
            response.message += (f"; warning: joint states missing for up to {gap:.2f} s "
                                 f"(the robot or the network could not keep up; interpolated)")
            self.get_logger().warning(response.message)
        self.get_logger().info(response.message)
        return response

    def _finish_interrupted(self, session: dict, writer, end_ns: int, fault: str) -> str:
        """Close an interrupted recording with the demonstration of what it holds, if it can."""
        try:
            demo = rec.build_demonstration(
                session["demo_id"], session["task"], session["joints"], session["fiducials"], session["arms"],
                self.kinematics, start_ns=session["start_ns"], end_ns=min(end_ns, self._last_bag_ns or end_ns),
                initial_arm=session["initial_arm"], object_ids=session["object_ids"], rate_hz=self.rate_hz,
                smoothing=self.smoothing, is_correction=session["is_correction"], source_bag=str(session["path"]))
            writer.write_demonstration(demo, timestamp_ns=self._last_bag_ns)
            writer.close()
            kept = f"its first {demo.num_steps} steps ({demo.duration:.1f} s) are kept"
        except (DataError, OSError) as exc:
            try:
                writer.close(finalize=False, mark_complete=False)
            except (DataError, OSError):
                pass
            kept = f"the raw topics recorded until then are kept ({exc}; run `lfd bag repair`)"
        message = f"recording {session['demo_id']!r} interrupted: {fault}; {kept} in {session['path']}, marked interrupted"
        self.get_logger().error(message)
        return message

    def shutdown(self) -> None:
        """On SIGINT while recording: keep what was recorded, closed as a raw-only bag."""
        with self._lock:
            if self._writer is not None:
                self._writer.set_custom("lfd.error", "recorder shut down while recording")
                self._writer.close(finalize=False, mark_complete=False)  # `lfd bag repair` completes it
                self.get_logger().warning(f"shut down while recording; raw topics kept in {self._writer.path}")
                self._writer, self._session = None, None


def main(args=None) -> None:
    # One thread: rclpy's MultiThreadedExecutor spins while a callback group is busy, a whole
    # core at 150 joint states/s (rtf 3), and a recorder that cannot keep up falls behind for
    # good; here a joint state costs ~0.3 ms. The stop service's waiting runs in a thread.
    if spin_node(DemoRecorderNode, args, executor="single", program="demo_recorder_node",
                 startup_errors=PARAMETER_ERRORS, before_destroy=DemoRecorderNode.shutdown):
        sys.exit(1)   # bad parameters (said on stderr)


if __name__ == "__main__":
    main()
