"""Recorder and bag benchmarks (prints figures; not a test).

- build_demonstration: a 60 s PR2 recording at 50 Hz joint states -> 10 Hz demonstration (FK of
  both arms with Pinocchio, smoothing, object poses);
- the recorder's JournalBagWriter (zstd chunks of at most CHUNK_SECONDS, each fsync-ed as it
  closes) vs the plain BagWriter (same layout, uncompressed, synced once): messages per second for
  raw /joint_states, and the cost of closing (summary + indexes) with the demonstration;
- bag sizes per second of recording.

    tools/with-overlay python benchmarks/bench_recording.py
"""
from __future__ import annotations

import pathlib
import tempfile
import time

import numpy as np
from sensor_msgs.msg import JointState

from lfd_data import bags
from lfd_sim_bridge import recording as rec

S = 1_000_000_000


def main() -> None:
    kin = rec.pr2_recorder_kinematics()
    names = list(kin.arm_joint_names[0]) + list(kin.arm_joint_names[1]) + list(rec.GRIPPER_JOINTS) + \
        ["torso_lift_joint", "head_pan_joint", "head_tilt_joint"] + [f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"]
    rng = np.random.default_rng(0)
    n = 60 * 50
    joints, fid = rec.JointLog(), rec.FiducialLog()
    q = np.cumsum(rng.normal(0, 0.003, (n, len(names))), axis=0) + 0.3
    for k in range(n):
        joints.append(k * 20_000_000, names, q[k])
        if k % 10 == 0:
            fid.append(k * 20_000_000, "red_block", 1, [0.6, 0.3, -0.2, 0, 0, 0, 1])
    t = time.perf_counter()
    d = rec.build_demonstration("bench", "pick_and_place", joints, fid, rec.ArmLog(), kin, start_ns=0, end_ns=(n - 1) * 20_000_000)
    dt = time.perf_counter() - t
    print(f"build_demonstration: 60 s at 50 Hz -> {d.num_steps} steps in {dt * 1e3:.0f} ms ({d.num_steps / dt:.0f} steps/s)")

    msgs = []
    for k in range(n):
        js = JointState(name=names, position=q[k].tolist(), velocity=[0.0] * len(names))
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(k * 20_000_000, S)
        msgs.append(js)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        t = time.perf_counter()
        with bags.BagWriter(tmp / "plain") as w:
            for k, m in enumerate(msgs):
                w.write("/joint_states", m, k * 20_000_000)
        plain = time.perf_counter() - t
        j = bags.JournalBagWriter(tmp / "journal").open()
        t = time.perf_counter()
        for k, m in enumerate(msgs):
            j.write("/joint_states", m, k * 20_000_000)
        journal = time.perf_counter() - t
        size_journal = j.mcap_path.stat().st_size
        t = time.perf_counter()
        j.write_demonstration(d, timestamp_ns=n * 20_000_000)
        j.close()
        fin = time.perf_counter() - t
        size_final = j.mcap_path.stat().st_size
        size_plain = (tmp / "plain" / "plain.mcap").stat().st_size
        print(f"BagWriter (plain, uncompressed, synced when closed): {n / plain:,.0f} joint states/s")
        print(f"JournalBagWriter (on disk at most {bags.CHUNK_SECONDS:g} s late, {j.chunks_flushed} chunks): "
              f"{n / journal:,.0f} joint states/s ({journal / plain:.2f}x the plain writer's time; 50 Hz needs 50/s)")
        print(f"close (summary + indexes) incl. the demonstration: {fin * 1e3:.0f} ms; "
              f"recording {size_journal / 1024:.0f} KiB -> final {size_final / 1024:.0f} KiB "
              f"(plain uncompressed {size_plain / 1024:.0f} KiB) for 60 s of 50 Hz joint states + the 10 Hz demonstration")


if __name__ == "__main__":
    main()
