"""``bag_player_node``: replay a bag's topics on their original names and types, in time.

Every message of the bag (``lfd_data.bags.iter_messages``, converted with
``lfd_data.bags.rosbags_to_rclpy``) is published on its recorded topic with its recorded type
at bag time / ``rate`` after the start (``rate`` 2.0 = twice as fast). With ``publish_clock``
(default) the bag's time is published on ``/clock`` (with every message and at least every 10 ms
of bag time in between), so nodes with ``use_sim_time`` follow the recording's clock; a recorded
``/clock`` topic is then not replayed (it would fight the player's). ``loop`` replays forever.
``/lfd/demonstration`` is published transient-local, so a late subscriber still gets it.
The node exits when the playback is done (unless looping). An unreadable bag is reported and the
node exits with status 1.

Parameters: ``bag`` (path of the bag folder), ``rate`` (1.0), ``loop`` (false),
``publish_clock`` (true), ``start_delay`` (0.5 s wall before the first message, so subscribers
can connect), ``wait_for_subscribers`` (false; true: first wait, up to 30 s, until every
replayed topic has a subscriber).
"""
from __future__ import annotations

import importlib
import sys
import threading
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock

from lfd_data import DataError, bags
from lfd_data.conversions import time_to_msg
from lfd_data.node_runner import spin_node

CLOCK_STEP_NS = 10_000_000


def message_class(msgtype: str):
    """``pkg/msg/Name`` -> the rclpy message class."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class BagPlayerNode(Node):
    def __init__(self) -> None:
        super().__init__("bag_player")
        self.bag = str(self.declare_parameter("bag", "").value)
        self.rate = float(self.declare_parameter("rate", 1.0).value)
        self.loop = bool(self.declare_parameter("loop", False).value)
        self.publish_clock = bool(self.declare_parameter("publish_clock", True).value)
        self.start_delay = float(self.declare_parameter("start_delay", 0.5).value)
        self.wait_for_subscribers = bool(self.declare_parameter("wait_for_subscribers", False).value)
        if not self.bag:
            raise DataError("parameter bag is empty: give the path of a bag folder (-p bag:=PATH)")
        if not self.rate > 0:
            raise DataError(f"parameter rate must be positive, got {self.rate}")
        reader = bags._open_reader(self.bag)  # fails now, with a clear message, if unreadable
        try:
            self.topics = {c.topic: c.msgtype for c in reader.connections}
            self.count = reader.message_count
        finally:
            reader.close()
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.publish_clock else None
        self.pubs = {}
        for topic, msgtype in self.topics.items():
            if topic == "/clock" and self.publish_clock:
                continue
            qos = QoSProfile(depth=100)
            if topic == bags.DEMONSTRATION_TOPIC:
                qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.pubs[topic] = self.create_publisher(message_class(msgtype), topic, qos)
        self.done = threading.Event()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._play, daemon=True)
        self._thread.start()
        self.get_logger().info(f"playing {self.bag}: {self.count} messages on {sorted(self.pubs)} at rate {self.rate:g}"
                               f"{', looping' if self.loop else ''}")

    def _publish_clock(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=time_to_msg(t_ns)))

    def _play(self) -> None:
        try:
            if self.wait_for_subscribers:
                deadline = time.monotonic() + 30.0
                pubs = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub is not None else [])
                while time.monotonic() < deadline and rclpy.ok() and any(p.get_subscription_count() == 0 for p in pubs):
                    time.sleep(0.05)
            time.sleep(self.start_delay)
            while rclpy.ok():
                self._play_once()
                if not self.loop:
                    break
            self.get_logger().info("playback finished")
        except DataError as exc:
            self.error = str(exc)
            self.get_logger().error(self.error)
        except Exception as exc:  # the context goes away on SIGINT
            if rclpy.ok():
                self.error = f"playback failed: {exc}"
                self.get_logger().error(self.error)
        finally:
            self.done.set()

    def _play_once(self) -> None:
        wall0 = time.monotonic()
        t0 = None
        clock_ns = None
        for topic, t_ns, obj in bags.iter_messages(self.bag):
            if not rclpy.ok():
                return
            if topic not in self.pubs:
                continue
            if t0 is None:
                t0 = clock_ns = t_ns
                self._publish_clock(t_ns)
            # Sleep until the message is due, ticking /clock through the gap.
            while True:
                due = wall0 + (t_ns - t0) / 1e9 / self.rate
                now = time.monotonic()
                if now >= due:
                    break
                if self.clock_pub is not None and clock_ns + CLOCK_STEP_NS < t_ns:
                    next_tick = wall0 + (clock_ns + CLOCK_STEP_NS - t0) / 1e9 / self.rate
                    time.sleep(max(0.0, min(due, next_tick) - now))
                    if time.monotonic() >= next_tick:
                        clock_ns += CLOCK_STEP_NS
                        self._publish_clock(clock_ns)
                else:
                    time.sleep(due - now)
            if t_ns > (clock_ns or 0):
                clock_ns = t_ns
                self._publish_clock(t_ns)
            self.pubs[topic].publish(bags.rosbags_to_rclpy(obj))


def _exit_code(node: BagPlayerNode) -> int:
    """After the playback: 1 if it failed, else 0 once the last messages had time to leave."""
    if node.error:
        return 1
    time.sleep(0.3)
    return 0


def main(args=None) -> None:
    sys.exit(spin_node(BagPlayerNode, args, executor="single", program="bag_player_node", startup_errors=(DataError,),
                       poll=0.1, until=lambda node: node.done.is_set(), exit_code=_exit_code))


if __name__ == "__main__":
    main()
