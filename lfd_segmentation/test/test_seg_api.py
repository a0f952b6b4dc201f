"""segment_demonstrations (per arm, forced breaks, labels unique across arms), bad input, progress and
cancel, smooth robot-like data, and the `lfd segment` command line."""
import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from lfd_data import ARM_LEFT, ARM_RIGHT, DataError, Segmentation
from lfd_segmentation import SegmentationCancelled, SegmentationConfig, SkillLibrary, fit, segment_demonstrations
from lfd_segmentation.synthetic import generate_bp_ar_hmm, smooth_pick_and_place
from seg_helpers import demo_from_arm_states, pick_and_place_demos

FAST = SegmentationConfig(chains=1, iterations=60, seed=1, jobs=1)


def _two_arm_demo(demo_id, seed):
    """Left arm does a pick-and-place (steps 0..~250), then the right arm takes over for ~100 steps."""
    Y, lab = smooth_pick_and_place(seed=seed, steps_per_skill=(45, 55))
    T1 = len(Y)
    Yr, _ = smooth_pick_and_place(seed=100 + seed, steps_per_skill=(45, 55), n_skills=2)
    left = np.vstack([Y, np.tile(Y[-1], (len(Yr), 1))])
    right = np.vstack([np.tile(Yr[0], (T1, 1)), Yr])
    right[:, 1] -= 0.5
    active = np.r_[np.zeros(T1, int), np.ones(len(Yr), int)]
    return demo_from_arm_states(demo_id, left, right, active), T1


def test_per_arm_segmentation_with_forced_breaks_and_unique_labels():
    demos, switches = zip(*[_two_arm_demo(f"d{i}", i) for i in range(3)])
    seg = segment_demonstrations(list(demos), FAST)
    assert {(d.demo_id, d.arm) for d in seg.demos} == {(f"d{i}", a) for i in range(3) for a in (ARM_LEFT, ARM_RIGHT)}
    seg.check_matches(list(demos))
    left = {l for d in seg.demos if d.arm == ARM_LEFT for l in d.labels if l >= 0}
    right = {l for d in seg.demos if d.arm == ARM_RIGHT for l in d.labels if l >= 0}
    assert left and right and not (left & right)
    assert min(right) > max(left)
    for d, T1 in zip(demos, switches):
        ld, rd = seg.for_demo(d.demo_id, ARM_LEFT), seg.for_demo(d.demo_id, ARM_RIGHT)
        assert np.all(ld.labels[T1:] == -1) and np.all(ld.labels[:T1] >= 0)
        assert np.all(rd.labels[:T1] == -1) and np.all(rd.labels[T1:] >= 0)
        assert all(s.end < T1 for s in ld.segments) and all(s.start >= T1 for s in rd.segments)
        assert rd.segments[0].start == T1          # the break at the arm switch
    m = seg.model
    assert [a["arm"] for a in m["arms"]] == ["left", "right"]
    assert set(m["arms"][0]["labels"]) == left and set(m["arms"][1]["labels"]) == right
    assert m["arms"][0]["label_offset"] == 0 and m["arms"][1]["label_offset"] == min(right)
    assert len(seg.chains) == 2
    json.dumps(seg.to_json_dict())                 # JSON-able, model included
    lib = SkillLibrary.from_segmentation(seg)
    assert set(lib.arms) == {ARM_LEFT, ARM_RIGHT}


def test_smooth_pick_and_place_gives_few_long_segments_with_breaks_at_the_gripper_actions():
    """Thesis-like smooth robot data (7-D pose + gripper, min-jerk reaches): no spray of tiny segments,
    and a segment boundary where the gripper closes, in every demonstration."""
    demos, truth = pick_and_place_demos(7)
    seg = segment_demonstrations(demos, SegmentationConfig(chains=2, iterations=300, seed=0, jobs=1))
    for d, t in zip(demos, truth):
        dl = seg.for_demo(d.demo_id, ARM_LEFT)
        assert 3 <= len(dl.segments) <= 14
        assert min(s.length for s in dl.segments) >= 5
        g = d.left_gripper
        change = np.flatnonzero(np.abs(np.diff(g)) > 1e-6)
        close_end = change[change < len(g) // 2].max() + 1
        bounds = [s.start for s in dl.segments[1:]]
        assert min(abs(b - close_end) for b in bounds) <= 3


@pytest.mark.parametrize("bad, match", [
    ("nan", "NaN"), ("short", "steps"), ("dims", "dimensions"),
])
def test_bad_arrays_are_refused_naming_the_sequence(bad, match):
    seqs, _, _ = generate_bp_ar_hmm(seed=0, T=50, d=2, features=[[0], [1]])
    if bad == "nan":
        seqs[1][10, 0] = np.nan
    elif bad == "short":
        seqs[1] = seqs[1][:3]
    else:
        seqs[1] = np.hstack([seqs[1], seqs[1]])
    with pytest.raises(DataError, match=match) as e:
        fit(seqs, FAST, names=["first", "second"])
    assert "second" in str(e.value)


def test_bad_demonstration_is_refused_naming_it():
    demos, _ = pick_and_place_demos(2)
    demos[1].left_pose[5, 0] = np.inf
    with pytest.raises(DataError, match="demo1"):
        segment_demonstrations(demos, FAST)
    with pytest.raises(DataError, match="no demonstrations given"):
        segment_demonstrations([], FAST)


def test_progress_reports_and_cancel():
    seqs, _, _ = generate_bp_ar_hmm(seed=0, T=200, d=2)
    seen = []
    fit(seqs, SegmentationConfig(chains=2, iterations=20, seed=0, jobs=1, progress_every=5), progress=seen.append)
    assert [(p.chain, p.iteration) for p in seen] == [(c, i) for c in range(2) for i in (5, 10, 15, 20)]
    assert seen[-1].fraction == pytest.approx(1.0) and all(p.num_modes > 0 for p in seen)
    for jobs in (1, 2):
        cancel = threading.Event()
        set_at = []

        def fire():
            set_at.append(time.monotonic())
            cancel.set()

        timer = threading.Timer(1.5 if jobs == 2 else 0.3, fire)
        timer.start()
        with pytest.raises(SegmentationCancelled):
            fit(seqs, SegmentationConfig(chains=2, iterations=100000, seed=0, jobs=jobs), cancel=cancel)
        # the behaviour: 100000 sweeps (hours) end with SegmentationCancelled soon after the event;
        # the latency itself (0.05-1.0 s on a loaded 2-core machine) is measured in benchmarks/bench_latency.py
        late = time.monotonic() - set_at[0]
        assert late < 60.0, f"cancel took {late:.2f} s with {jobs} job(s)"
        timer.cancel()
    import multiprocessing
    deadline = time.time() + 5
    while multiprocessing.active_children() and time.time() < deadline:
        time.sleep(0.1)
    assert not multiprocessing.active_children()    # the cancelled workers are gone


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "lfd_executive.cli", "segment", *args], capture_output=True, text=True,
                          timeout=300)


def test_command_line_on_npz_with_plot_and_library(tmp_path):
    seqs, truth, (A, _) = generate_bp_ar_hmm(seed=1, T=200, d=2, features=[[0, 1], [1, 2], [0, 2]])
    npz = tmp_path / "demos.npz"
    np.savez(npz, b=seqs[1], a=seqs[0], c=seqs[2])
    out, fig, lib = tmp_path / "res.json", tmp_path / "fig.png", tmp_path / "lib.json"
    r = _cli(str(npz), "--out", str(out), "--chains", "2", "--iterations", "80", "--seed", "5", "--jobs", "1",
             "--plot", str(fig), "--save-library", str(lib))
    assert r.returncode == 0, r.stderr
    assert "%" in r.stderr     # the progress bar
    data = json.loads(out.read_text())
    assert [d["name"] for d in data["demos"]] == ["a", "b", "c"]
    assert {"demos", "num_modes", "log_likelihood", "seed", "chains"} <= set(data)
    assert data["seed"] == 5 and len(data["chains"]) == 2 and all("seed" in c and "log_likelihood" in c for c in data["chains"])
    d0 = data["demos"][0]
    assert len(d0["labels"]) == 200 and d0["segments"][0]["start"] == 0 and d0["segments"][-1]["end"] == 199
    seg = Segmentation.from_json_dict(data)
    from lfd_segmentation import hamming_distance
    assert hamming_distance(truth, [d.labels for d in seg.demos]) <= 0.10
    assert fig.stat().st_size > 10000
    assert SkillLibrary.load(str(lib)).arm_entry(ARM_LEFT) is not None
    # recognition with the saved library from the command line
    np.savez(tmp_path / "new.npz", x=seqs[0])
    r = _cli(str(tmp_path / "new.npz"), "--out", str(tmp_path / "r2.json"), "--chains", "1", "--iterations", "60",
             "--jobs", "1", "--library", str(lib), "--quiet")
    assert r.returncode == 0, r.stderr
    again = json.loads((tmp_path / "r2.json").read_text())
    first_labels = np.array(data["demos"][0]["labels"])
    assert np.mean(np.array(again["demos"][0]["labels"]) == first_labels) >= 0.9


def test_command_line_errors_are_clear(tmp_path):
    npz = tmp_path / "bad.npz"
    np.savez(npz, good=np.random.default_rng(0).standard_normal((50, 3)), broken=np.full((50, 3), np.nan))
    r = _cli(str(npz), "--out", str(tmp_path / "o.json"), "--iterations", "5", "--chains", "1")
    assert r.returncode == 2 and "broken" in r.stderr and "NaN" in r.stderr and "Traceback" not in r.stderr
    r = _cli(str(tmp_path / "missing"), "--out", str(tmp_path / "o.json"))
    assert r.returncode == 2 and "missing" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "junk.npz").write_text("not a zip")
    r = _cli(str(tmp_path / "junk.npz"), "--out", str(tmp_path / "o.json"))
    assert r.returncode == 2 and "junk.npz" in r.stderr and "Traceback" not in r.stderr


def test_command_line_on_bags(tmp_path):
    from lfd_data.bags import write_demonstration_bag
    demos, _ = pick_and_place_demos(2)
    for d in demos:
        write_demonstration_bag(str(tmp_path / "bags" / d.demo_id), d)
    out, fig = tmp_path / "seg.json", tmp_path / "seg.png"
    r = _cli(str(tmp_path / "bags"), "--out", str(out), "--chains", "2", "--iterations", "40", "--jobs", "1",
             "--plot", str(fig))
    assert r.returncode == 0, r.stderr
    seg = Segmentation.load(str(out))
    seg.check_matches(demos)
    assert [d.demo_id for d in seg.demos] == ["demo0", "demo1"] and all(d.arm == ARM_LEFT for d in seg.demos)
    assert seg.model["arms"][0]["preprocessing"]["scale"] and fig.stat().st_size > 10000


def test_an_arm_active_for_a_single_step_is_not_modelled_and_does_not_fail():
    demos, _ = pick_and_place_demos(2)
    demos[0].active_arm[100] = ARM_RIGHT          # a one-step glitch of the active arm
    demos[0].arm_switches = None
    demos[0].__post_init__()
    seg = segment_demonstrations(demos, FAST)
    assert all(d.arm == ARM_LEFT for d in seg.demos)
    left = seg.for_demo("demo0", ARM_LEFT)
    assert left.labels[100] == -1 and all(s.end < 100 or s.start > 100 for s in left.segments)


def test_model_settings_from_parameters_are_typed_and_checked():
    """One home for the settings nodes and command lines expose (config.MODEL_PARAMETERS)."""
    from lfd_segmentation.config import MODEL_PARAMETERS, config_from_parameters, parameter_defaults

    defaults = parameter_defaults()
    assert set(defaults) == set(MODEL_PARAMETERS) and defaults["prior_mean"] == "identity" and defaults["k_precision"] == 1.0
    cfg = config_from_parameters({"prior_mean": "zero", "k_precision": "100", "affine": "false", "ar_order": "2",
                                  "resample_k_precision": "false"}, chains=3, seed=7)
    assert (cfg.prior_mean, cfg.k_precision, cfg.affine, cfg.ar_order, cfg.chains, cfg.seed) == ("zero", 100.0, False, 2, 3, 7)
    assert cfg.resample_k_precision is False
    assert isinstance(cfg.k_precision, float) and isinstance(cfg.ar_order, int)
    assert config_from_parameters(defaults) == SegmentationConfig()
    with pytest.raises(DataError, match="unknown segmentation setting 'kappa'"):
        config_from_parameters({"kappa": 3})
    with pytest.raises(DataError, match="k_precision='lots' is not a float"):
        config_from_parameters({"k_precision": "lots"})
    with pytest.raises(DataError, match="prior_mean must be"):
        config_from_parameters({"prior_mean": "one"})
    with pytest.raises(DataError, match="affine='maybe'"):
        config_from_parameters({"affine": "maybe"})
