"""The learning pipeline: demonstrations -> segmentation -> frames -> DMP exemplars -> FSA.

Thesis Algorithm 5 steps 1-4 (and Algorithm 4 steps 1-3): segment with the BP-AR-HMM (per arm,
forced breaks at arm switches), detect each segment's coordinate frame, learn a DMP for every
segment, build the FSA and split it semantically. Pure core: no rclpy.

Who runs each stage is the ``stages`` argument (:mod:`lfd_executive.stages`): the cores in this
process (default, ``lfd learn``) or the stage nodes over DDS (learning_node:
:class:`lfd_executive.stage_clients.GraphStages`); the composition here is the same for both.
"""
from __future__ import annotations

import pathlib
import threading
from dataclasses import asdict, dataclass, field
from typing import Callable

from lfd_data import ARM_NAMES, DataError, Demonstration

from lfd_executive.task_model import TaskModel, exemplar_key


@dataclass
class LearningConfig:
    chains: int = 10                 # thesis: 10 chains x 1000 iterations
    iterations: int = 1000
    seed: int = 0
    jobs: int = 0                    # parallel chain processes (0 = all cores)
    frame_threshold: float = 0.0     # metres (<= 0: lfd_frames' default)
    dmp_basis: str = "fourier"
    dmp_num_bases: int = 0           # 0: the DMP's default
    segmentation: dict = field(default_factory=dict)   # further SegmentationConfig fields (e.g. sigma_scale)


@dataclass
class LearningProgress:
    stage: str                       # "segment", "frames", "dmp", "fsa", "write", "done"
    fraction: float
    message: str
    chain: int = 0
    iteration: int = 0
    total_iterations: int = 0
    log_likelihood: float = 0.0
    num_modes: int = 0


class LearningCancelled(RuntimeError):
    pass


def learn_task(demos: list[Demonstration], config: LearningConfig | None = None,
               progress: Callable[[LearningProgress], None] | None = None,
               cancel: threading.Event | None = None, task_name: str = "", stages=None) -> TaskModel:
    """Learn a task model from demonstrations (Algorithm 5 steps 1-4).

    ``stages``: who runs segmentation, frames, DMPs and the FSA (:mod:`lfd_executive.stages`;
    default: in this process). Input and stages are checked before any work.
    """
    from lfd_segmentation import SegmentationCancelled, SegmentationConfig

    from lfd_executive.stages import InProcessStages

    stages = stages or InProcessStages()
    config = config or LearningConfig()
    report = progress or (lambda p: None)
    if not demos:
        raise DataError("no demonstrations to learn from")
    ids = [d.demo_id for d in demos]
    if len(set(ids)) != len(ids):
        raise DataError(f"duplicate demonstration ids: {sorted({i for i in ids if ids.count(i) > 1})}")
    objects = demos[0].object_ids
    for d in demos:
        d.validate()
        if d.object_ids != objects:
            raise DataError(f"demonstration {d.demo_id!r} has objects {d.object_ids}, others {objects}")
    task_name = task_name or demos[0].task_name
    stages.check()      # every stage reachable, before the long work

    def check_cancel():
        if cancel is not None and cancel.is_set():
            raise LearningCancelled("learning cancelled")

    # 1. segmentation (the bulk of the time: 0..0.8 of the progress)
    seg_config = SegmentationConfig(**{**config.segmentation, "chains": config.chains, "iterations": config.iterations,
                                       "seed": config.seed, **({"jobs": config.jobs} if config.jobs else {})})

    done_per_chain: dict[int, int] = {}

    def seg_progress(p):
        # chains run in parallel processes: the overall fraction is the sum over chains
        done_per_chain[p.chain] = p.iteration
        total = max(1, p.total_iterations * config.chains)
        done = sum(done_per_chain.values())
        report(LearningProgress("segment", 0.8 * min(1.0, done / total),
                                f"segmenting: chain {p.chain} iteration {p.iteration}/{p.total_iterations}",
                                p.chain, p.iteration, p.total_iterations, p.log_likelihood, p.num_modes))

    report(LearningProgress("segment", 0.0, f"segmenting {len(demos)} demonstrations"))
    try:
        segmentation = stages.segment(demos, seg_config, progress=seg_progress, cancel=cancel)
    except SegmentationCancelled as exc:
        raise LearningCancelled(str(exc)) from exc
    check_cancel()

    return model_from_segmentation(demos, segmentation, config, progress=report, cancel=cancel, task_name=task_name,
                                   stages=stages)


def model_from_segmentation(demos: list[Demonstration], segmentation, config: LearningConfig | None = None,
                            progress: Callable[[LearningProgress], None] | None = None,
                            cancel: threading.Event | None = None, task_name: str = "", stages=None) -> TaskModel:
    """Algorithm 5 steps 2-4 on a given segmentation: coordinate frames, a DMP per segment, the FSA."""
    from lfd_fsa.sequencing import MIN_EXEMPLAR_LENGTH

    from lfd_executive.stages import InProcessStages

    stages = stages or InProcessStages()
    config = config or LearningConfig()
    report = progress or (lambda p: None)

    def check_cancel():
        if cancel is not None and cancel.is_set():
            raise LearningCancelled("learning cancelled")

    # 2. coordinate frames
    report(LearningProgress("frames", 0.8, "detecting coordinate frames"))
    segmentation, decisions = stages.detect_frames(demos, segmentation, config.frame_threshold)
    check_cancel()

    # 3. a DMP per segment (exemplar)
    report(LearningProgress("dmp", 0.85, "learning a DMP per segment"))
    by_id = {d.demo_id: d for d in demos}
    keys, trajectories = [], []
    for seg in segmentation.segments():
        d = by_id[seg.demo_id]
        if seg.length < MIN_EXEMPLAR_LENGTH:
            continue  # too short for a DMP; the sequencers skip such exemplars (lfd_fsa)
        # Under the VAR(1) model a step's label explains the transition y_{t-1} -> y_t
        # (lfd_segmentation.preprocess.design), so a segment labelled from ``start`` is the motion from
        # y_{start-1}, the previous segment's last sample: where the robot stands when it begins, having
        # executed the previous segment's DMP to that goal. Cut at ``start`` instead, consecutive DMPs
        # leave out the step between two segments, a jump of 1 cm at 0.1 m/s that the next plan carries
        # (decaying only with the phase) into its movement. Such a segment starts mid-motion, its
        # gripper included (a carry cut as the grasp still closes): the replay plans it with the
        # exemplar's start velocity, the gripper's rate too (lfd_executive.replay, "Start state").
        sl = slice(max(seg.start - 1, 0), seg.end + 1)
        keys.append(exemplar_key(seg))
        trajectories.append((d.times[sl] - d.times[sl.start], d.ee_pose(seg.arm)[sl], d.gripper(seg.arm)[sl]))
    learned = stages.learn_dmps(trajectories, config.dmp_basis, config.dmp_num_bases, cancel=cancel)
    check_cancel()
    dmps = dict(zip(keys, learned))

    # 4. FSA and semantic splitting
    report(LearningProgress("fsa", 0.9, "building the FSA and splitting it semantically"))
    fsa_basic, fsa_split = stages.build_fsa(demos, segmentation)
    return TaskModel(task_name=task_name or demos[0].task_name, demonstrations=list(demos), segmentation=segmentation,
                     frame_decisions=[_decision_dict(x) for x in decisions], dmps=dmps,
                     fsa_basic=fsa_basic, fsa_split=fsa_split, seed=config.seed, config=asdict(config))


def _decision_dict(decision) -> dict:
    return asdict(decision) if hasattr(decision, "__dataclass_fields__") else dict(decision)


def write_model(model: TaskModel, model_dir: str | pathlib.Path, overwrite: bool = False,
                progress: Callable[[LearningProgress], None] | None = None, pictures: bool = True) -> pathlib.Path:
    """Write the model files and (``pictures``) its pictures: segmentation plot, FSA before/after
    splitting (rendering them takes seconds, minutes for hundreds of segments; replay needs none)."""
    from lfd_data.atomic import directory_aside
    from lfd_segmentation.plot import plot_segmentation

    report = progress or (lambda p: None)
    report(LearningProgress("write", 0.95, f"writing the model to {model_dir}"))
    root = check_model_dir(model_dir, overwrite)
    root.parent.mkdir(parents=True, exist_ok=True)
    by_id = {d.demo_id: d for d in model.demonstrations}
    seg = model.segmentation
    # Written aside and swapped in only when complete: a failure leaves an old model as it was.
    with directory_aside(root) as staged:
        if pictures:
            plot_segmentation([(f"{d.demo_id} ({ARM_NAMES[d.arm]})", by_id[d.demo_id].arm_state(d.arm), d.labels)
                               for d in seg.demos], str(staged / "segmentation.png"),
                              title=f"BP-AR-HMM segmentation (seed {seg.seed}, {seg.num_motion_categories} motion categories)")
            model.fsa_basic.render(str(staged / "fsa_basic.png"))
            model.fsa_split.render(str(staged / "fsa.png"))
        model.pictures = {"segmentation": "segmentation.png", "fsa_basic": "fsa_basic.png", "fsa": "fsa.png"} if pictures else {}
        model.save(staged, overwrite=True, atomic=False)
    report(LearningProgress("done", 1.0, f"model written to {root}"))
    return root


def check_model_dir(model_dir: str | pathlib.Path, overwrite: bool = False) -> pathlib.Path:
    """Check, before learning, that a model can be written to ``model_dir``.

    A missing folder (its nearest existing parent writable) or an empty one is fine; an existing
    model is refused unless ``overwrite``; a non-empty folder that holds no model is always
    refused (replacing it would delete files that are not lfd's). Raises :class:`DataError`.
    """
    from lfd_data.atomic import check_output_dir

    root = pathlib.Path(model_dir)
    if str(model_dir).strip() == "":
        raise DataError("no model folder given")
    check_output_dir(root, overwrite=True, what="model folder")
    if root.is_dir() and any(root.iterdir()):
        if not (root / "model.json").is_file():
            raise DataError(f"{root} is not empty and holds no model; choose an empty or new folder")
        if not overwrite:
            raise DataError(f"{root} already holds a model; choose another folder or allow overwriting (--overwrite)")
    return root
