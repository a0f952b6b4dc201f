"""How much of a recording a crash at a random moment loses (prints figures; not a test).

Re-records every shipped bag's raw messages (``/joint_states``, ``/fiducials``,
``/lfd/active_arm``, in their sim-time order) with the recorder's writer
(:class:`lfd_data.bags.JournalBagWriter`) and, after every message, reads back what is on disk
with :func:`lfd_data.bags.scan_mcap` (mcap's stream reader): a SIGKILL or power loss right then
keeps exactly that. The writer closes a chunk when it would span more than ``CHUNK_SECONDS`` of
message time, or ``CHUNK_SECONDS`` of wall time after the last flush; here the messages are
written faster than real time, so only the message-time rule acts (the worst case: a real
recording also flushes on wall time).

    tools/with-overlay python benchmarks/bench_crash_loss.py
"""
from __future__ import annotations

import pathlib
import tempfile

import numpy as np

from lfd_data import bags

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> None:
    lost_msgs, lost_s = [], []
    for bag in sorted(ROOT.glob("bags/*/*/metadata.yaml")):
        msgs, _ = bags.scan_mcap(bag.parent / f"{bag.parent.name}.mcap")
        raw = [m for m in msgs if m[0] != bags.DEMONSTRATION_TOPIC]
        with tempfile.TemporaryDirectory() as tmp:
            w = bags.JournalBagWriter(pathlib.Path(tmp) / "b", durable=False).open()
            for k, (topic, msgtype, t, data) in enumerate(raw):
                w.write_raw(topic, msgtype, data, t)
                on_disk = len(bags.scan_mcap(w.mcap_path)[0])
                lost_msgs.append(k + 1 - on_disk)
                lost_s.append((t - raw[on_disk][2]) / 1e9 if on_disk <= k else 0.0)
            w.close()
    lost_msgs, lost_s = np.array(lost_msgs), np.array(lost_s)
    print(f"crash after a random message of the 12 shipped recordings ({len(lost_msgs)} crash points): "
          f"lost {lost_msgs.mean():.1f} messages on average (median {np.median(lost_msgs):.0f}, max {lost_msgs.max()}), "
          f"{lost_s.mean():.2f} s of recording on average (max {lost_s.max():.2f} s; CHUNK_SECONDS {bags.CHUNK_SECONDS:g})")


if __name__ == "__main__":
    main()
