"""Scores of a segmentation: the normalised Hamming distance after the optimal one-to-one
matching of labels (as in NPBayesHMM's ``calcHammingDistance.m``; the matching by the Hungarian
algorithm), for synthetic data against its true modes (thesis Ch. 4.5) and for the robot's own
demonstrations against the scripted teacher's phases (:mod:`lfd_data.phases`,
:func:`matched_hamming`); and how much of it is shared across demonstrations (:func:`sharing`,
thesis Fig. 4.4)."""
from __future__ import annotations

import numpy as np


def hamming_distance(truth, estimate, match: bool = True) -> float:
    """Fraction of steps whose label differs from the truth, after mapping estimated labels to
    true labels one-to-one so that agreement is largest (``match=False``: compare as they are)."""
    t = np.concatenate([np.asarray(x).ravel() for x in truth]) if isinstance(truth, (list, tuple)) else np.asarray(truth).ravel()
    e = np.concatenate([np.asarray(x).ravel() for x in estimate]) if isinstance(estimate, (list, tuple)) else np.asarray(estimate).ravel()
    if t.shape != e.shape:
        raise ValueError(f"label sequences differ in length ({t.size} vs {e.size})")
    if t.size == 0:
        return 0.0
    if not match:
        return float(np.mean(t != e))
    from scipy.optimize import linear_sum_assignment
    ut, ti = np.unique(t, return_inverse=True)
    ue, ei = np.unique(e, return_inverse=True)
    C = np.zeros((len(ut), len(ue)))
    np.add.at(C, (ti, ei), 1.0)
    r, c = linear_sum_assignment(-C)
    return float(1.0 - C[r, c].sum() / t.size)


def label_mapping(truth, estimate) -> dict:
    """The optimal estimate-label -> truth-label matching used by :func:`hamming_distance`."""
    from scipy.optimize import linear_sum_assignment
    t = np.concatenate([np.asarray(x).ravel() for x in truth])
    e = np.concatenate([np.asarray(x).ravel() for x in estimate])
    ut, ti = np.unique(t, return_inverse=True)
    ue, ei = np.unique(e, return_inverse=True)
    C = np.zeros((len(ut), len(ue)))
    np.add.at(C, (ti, ei), 1.0)
    r, c = linear_sum_assignment(-C)
    return {int(ue[j]): int(ut[i]) for i, j in zip(r, c)}


def sharing(labels_by_demo, demo_ids=None) -> dict:
    """How much of a segmentation is shared across demonstrations (thesis Fig. 4.4: "consistently
    recognizes repeated skills across demonstrations"); the definition of
    ``shared/tools/sharing_score.py``.

    ``labels_by_demo``: one motion-category label sequence per demonstration (per demonstration
    and arm). A time step is *shared* when its category also occurs in at least half of the
    other demonstrations (at least one). Returns ``shared_fraction`` over all time steps of all
    demonstrations, ``need`` (how many other demonstrations that is), ``num_categories``,
    ``single_demo_categories`` (used by one demonstration only) and ``per_demo``: for each
    demonstration its ``categories`` (in order of first use), those it ``shares`` with at least
    ``need`` others, those it has ``own`` (no other demonstration uses them), and its
    ``shared_fraction``.

    ``demo_ids`` (one per sequence): which demonstration each sequence is of, for a two-arm task
    whose demonstrations give one sequence per arm: "the other demonstrations" are then the other
    demonstration ids, not the other sequences (pooling both arms' sequences as demonstrations
    would ask a left-arm category to be used by half of all the arms' sequences: for the table
    assembly's 8 demonstrations, by 8 of the 15 others, which no one-arm category can be). Without
    it every sequence is a demonstration of its own, as ``shared/tools/sharing_score.py`` counts.

    Steps labelled -1 (an arm's steps while the other arm is active, ``segment_demonstrations``)
    are no motion category and are left out: counted, they would make half of a two-arm task's
    steps "shared" by every demonstration (the shared tool counts them; one-arm tasks have none).
    """
    seqs = [s[s >= 0] for s in (np.asarray(x).ravel() for x in labels_by_demo)]
    ids = list(range(len(seqs))) if demo_ids is None else list(demo_ids)
    if len(ids) != len(seqs):
        raise ValueError(f"{len(ids)} demonstration ids for {len(seqs)} label sequences")
    users: dict = {}
    for i, s in zip(ids, seqs):
        for lab in np.unique(s):
            users.setdefault(lab.item(), set()).add(i)
    need = max(1, len(set(ids)) // 2)
    per_demo, shared_steps, total = [], 0, 0
    for i, s in zip(ids, seqs):
        _, first = np.unique(s, return_index=True)
        cats = [s[j].item() for j in sorted(first)]
        shares = [c for c in cats if len(users[c] - {i}) >= need]
        ok = np.isin(s, shares) if len(s) else np.zeros(0, bool)
        shared_steps += int(ok.sum())
        total += len(s)
        per_demo.append({"categories": cats, "shares": shares, "own": [c for c in cats if users[c] == {i}],
                         "shared_fraction": float(ok.mean()) if len(s) else 0.0})
    return {"shared_fraction": shared_steps / max(1, total), "need": need, "num_categories": len(users),
            "single_demo_categories": sorted(c for c, u in users.items() if len(u) == 1), "per_demo": per_demo}


def matched_hamming(truth_by_demo, estimate_by_demo) -> dict:
    """Normalised Hamming distance of a segmentation to the true phases with one one-to-one
    matching of estimated to true labels for all demonstrations jointly (the Hungarian
    algorithm, as :func:`hamming_distance`), and each demonstration's distance under that same
    matching. True labels may be any hashable values (e.g. the teacher's skill names); an
    estimated label left unmatched (more categories than true labels) counts as wrong wherever
    it is used.

    Returns ``distance``, ``mapping`` (estimated label -> true label), ``per_demo`` (distances)
    and ``num_steps``.
    """
    from scipy.optimize import linear_sum_assignment

    truth = [np.asarray(x, dtype=object).ravel() for x in truth_by_demo]
    est = [np.asarray(x).ravel() for x in estimate_by_demo]
    if len(truth) != len(est):
        raise ValueError(f"{len(truth)} true label sequences but {len(est)} estimated ones")
    for i, (t, e) in enumerate(zip(truth, est)):
        if t.shape != e.shape:
            raise ValueError(f"demonstration {i}: label sequences differ in length ({t.size} vs {e.size})")
    t_all = np.concatenate(truth) if truth else np.zeros(0, dtype=object)
    e_all = np.concatenate(est) if est else np.zeros(0)
    if t_all.size == 0:
        return {"distance": 0.0, "mapping": {}, "per_demo": [0.0] * len(truth), "num_steps": 0}
    ut = sorted(set(t_all.tolist()), key=str)
    ue = sorted(set(e_all.tolist()), key=str)
    ti = {v: i for i, v in enumerate(ut)}
    ei = {v: i for i, v in enumerate(ue)}
    C = np.zeros((len(ut), len(ue)))
    np.add.at(C, ([ti[v] for v in t_all.tolist()], [ei[v] for v in e_all.tolist()]), 1.0)
    r, c = linear_sum_assignment(-C)
    mapping = {ue[j]: ut[i] for i, j in zip(r, c)}
    per_demo = []
    for t, e in zip(truth, est):
        mapped = np.array([mapping.get(v, None) for v in e.tolist()], dtype=object)
        per_demo.append(float(np.mean([m is None or m != v for m, v in zip(mapped.tolist(), t.tolist())])) if t.size else 0.0)
    return {"distance": float(1.0 - C[r, c].sum() / t_all.size), "mapping": mapping, "per_demo": per_demo,
            "num_steps": int(t_all.size)}
