"""Semantic splitting of FSA nodes (thesis Ch. 5.3.2).

For every node N_k with more than one parent, every split of its parents into two disjoint
non-empty sets P_in, P_out is examined, with exemplar sets E_in = {e in E_k : prev(e) in P_in},
E_out likewise. N_k is split when

  (a) "frame":     the coordinate-frame sets of E_in and E_out are disjoint, or
  (b) "successor": the successor sets D_in = {next(e) : e in E_in} and D_out are disjoint, or
  (c) "length":    the exemplar lengths of E_in and E_out differ significantly by a two-sample
                   Kolmogorov-Smirnov test: split when p < alpha (alpha = 0.05).

On (c): the thesis prints "split if z < K_alpha", but z = G sqrt(|E_in||E_out| / (|E_in|+|E_out|))
*exceeds* the critical value when the distributions differ (DESIGN.md), so the statistically
correct direction is used. The p-value comes from ``scipy.stats.ks_2samp(method="auto")``: the
exact distribution of G for the small samples an LfD data set gives (it cannot reach p < 0.05
with fewer than 3 or 4 exemplars a side, which is the right answer for so little evidence), the
asymptotic one only for very large samples, or where scipy's exact computation fails (it does for
a few small statistics, with p near 1). The asymptotic p-value would be badly wrong for small
samples (G = 1 with 5 exemplars a side: asymptotic p ~ 0.0, exact p = 0.0079). z is recorded beside it.

A split deletes N_k and creates N_k-A with E_in (the parents in P_in lead to it) and N_k-B with
E_out (the parents in P_out lead to it); each keeps the successors of its own exemplars (the
printed rules repeat N_k-A; this is their intent, see DESIGN.md). The exemplars' prev/next node
names follow from the demonstration sequences, so the neighbours of a split node see the new names.

Order (deterministic): nodes are visited in :func:`lfd_fsa.fsa.node_sort_key` order (arm, motion
category, split tag); a node's parents are sorted the same way, and the bipartitions are enumerated
by the size of P_in (1, 2, ..., p//2; for an even p at size p/2 only those with P_in holding the
first parent, so each bipartition appears once), combinations in lexicographic order. The
criteria are tried criterion-major: every bipartition by (a) first, then every one by (b), then by
(c), so that disjoint frames or successors (direct semantic evidence) win over a difference in
length distributions; the first (criterion, bipartition) that holds is applied, recording the
criterion, and the scan restarts from the first node. It ends when
a full pass splits nothing. Every split leaves two non-empty nodes, so there are at most
|exemplars| - |motion categories| splits.

There are 2^(p-1) - 1 bipartitions of p parents; at most ``max_bipartitions`` (default 4096, all of
them up to p = 13) are examined per node visit, the smallest P_in first; when the cap cuts the
enumeration short a note says so in ``Fsa.notes``.
"""
from __future__ import annotations

import itertools
import math
import warnings
from typing import Iterator, Sequence

import numpy as np
from scipy import stats

from lfd_fsa.fsa import Fsa, FsaNode, SemanticSplit, node_name, node_sort_key

CRITERIA = ("frame", "successor", "length")
DEFAULT_ALPHA = 0.05
DEFAULT_MAX_BIPARTITIONS = 4096
NOTE_PREFIX = "semantic splitting: "
SPLIT_SETTINGS = ("alpha", "max_bipartitions", "criteria", "ks_test")


def bipartitions(parents: Sequence[str], limit: int | None = None) -> Iterator[tuple[tuple[str, ...], tuple[str, ...]]]:
    """All splits of ``parents`` into (P_in, P_out), both non-empty, each exactly once, in the documented order."""
    p = list(parents)
    n = len(p)
    count = 0
    for k in range(1, n // 2 + 1):
        for combo in itertools.combinations(range(n), k):
            if 2 * k == n and combo[0] != 0:
                continue
            if limit is not None and count >= limit:
                return
            count += 1
            chosen = set(combo)
            yield tuple(p[i] for i in combo), tuple(p[i] for i in range(n) if i not in chosen)


def num_bipartitions(p: int) -> int:
    return 2 ** (p - 1) - 1 if p >= 1 else 0


def ks_length_test(lengths_in: Sequence[int], lengths_out: Sequence[int]) -> tuple[float, float]:
    """(z, p) of the two-sample Kolmogorov-Smirnov test on exemplar lengths (thesis Ch. 5.3.2).

    z = G sqrt(n m / (n + m)) with G = sup_x |F_in(x) - F_out(x)|; p from scipy.stats.ks_2samp.
    """
    a = np.asarray(lengths_in, float)
    b = np.asarray(lengths_out, float)
    if len(a) == 0 or len(b) == 0:
        return 0.0, 1.0
    with warnings.catch_warnings():
        # scipy's exact computation gives up for a few small statistics (p near 1) and falls back
        # to the asymptotic p-value with a RuntimeWarning; that answer is kept, without the noise.
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ks_2samp(a, b, alternative="two-sided", method="auto")
    g = float(res.statistic)
    z = g * math.sqrt(len(a) * len(b) / (len(a) + len(b)))
    return z, float(res.pvalue)


def split_criterion(fsa: Fsa, e_in: Sequence[int], e_out: Sequence[int], alpha: float = DEFAULT_ALPHA,
                    criteria: Sequence[str] = CRITERIA) -> tuple[str, float, float] | None:
    """The first of (a) frame, (b) successor, (c) length that says split E_in from E_out, as (criterion, z, p); else None."""
    ex = fsa.exemplars
    if "frame" in criteria:
        if {ex[i].coordinate_frame for i in e_in}.isdisjoint({ex[i].coordinate_frame for i in e_out}):
            return "frame", 0.0, 1.0
    if "successor" in criteria:
        if {ex[i].next_node for i in e_in}.isdisjoint({ex[i].next_node for i in e_out}):
            return "successor", 0.0, 1.0
    if "length" in criteria:
        z, p = ks_length_test([ex[i].length for i in e_in], [ex[i].length for i in e_out])
        if p < alpha:
            return "length", z, p
    return None


def _find_split(fsa: Fsa, alpha: float, max_bipartitions: int, criteria: Sequence[str],
                notes: list[str]) -> tuple[SemanticSplit, FsaNode, FsaNode] | None:
    for name, node in fsa.nodes.items():
        if node.is_terminal:
            continue
        members = node.members
        prev = {i: fsa.exemplars[i].previous_node for i in members}
        parents = sorted(set(prev.values()), key=lambda k: node_sort_key(k, fsa.nodes))
        if len(parents) < 2:
            continue
        total = num_bipartitions(len(parents))
        if total > max_bipartitions:
            note = (f"{NOTE_PREFIX}node {name}: {len(parents)} parents give {total} bipartitions; only the first "
                    f"{max_bipartitions} (smallest P_in first) were examined")
            if note not in notes:
                notes.append(note)
        parts = []
        for p_in, p_out in bipartitions(parents, max_bipartitions):
            pin = set(p_in)
            parts.append((p_in, p_out, [i for i in members if prev[i] in pin], [i for i in members if prev[i] not in pin]))
        verdict = None
        for criterion in criteria:              # criterion-major: all bipartitions by (a), then (b), then (c)
            for p_in, p_out, e_in, e_out in parts:
                verdict = split_criterion(fsa, e_in, e_out, alpha, (criterion,))
                if verdict is not None:
                    break
            if verdict is not None:
                break
        if verdict is not None:
            criterion, z, p = verdict
            tag_a, tag_b = node.split_tag + "A", node.split_tag + "B"
            a = FsaNode(node_name(node.arm, node.motion_category, tag_a), node.arm, node.motion_category, tag_a, tuple(e_in))
            b = FsaNode(node_name(node.arm, node.motion_category, tag_b), node.arm, node.motion_category, tag_b, tuple(e_out))
            return SemanticSplit(name, a.name, b.name, criterion, tuple(p_in), tuple(p_out), z, p), a, b
    return None


def semantic_split(fsa: Fsa, alpha: float = DEFAULT_ALPHA, max_bipartitions: int = DEFAULT_MAX_BIPARTITIONS,
                   criteria: Sequence[str] = CRITERIA) -> Fsa:
    """Semantic splitting (thesis Ch. 5.3.2) until no split applies; returns a new :class:`Fsa`.

    The input is not changed. ``result.splits`` lists every split in order, with the criterion
    that caused it (and z, p for the length test). ``criteria`` may name a subset of
    ("frame", "successor", "length") to switch tests off (for ablations); the default uses all three.
    """
    if not 0.0 < float(alpha) < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    if int(max_bipartitions) < 1:
        raise ValueError(f"max_bipartitions must be >= 1, got {max_bipartitions}")
    unknown = set(criteria) - set(CRITERIA)
    if unknown:
        raise ValueError(f"unknown splitting criteria {sorted(unknown)}; known: {list(CRITERIA)}")
    enabled = tuple(c for c in CRITERIA if c in criteria)
    notes = list(fsa.notes)
    settings = dict(fsa.settings, alpha=float(alpha), max_bipartitions=int(max_bipartitions), criteria=list(enabled),
                    ks_test="scipy.stats.ks_2samp(method='auto'), split when p < alpha")
    current = Fsa(fsa.task_name, fsa.object_ids, fsa.exemplars, fsa.sequences, fsa.nodes, fsa.splits, True,
                  settings, notes, fsa.source)
    splits = list(fsa.splits)
    while True:
        found = _find_split(current, float(alpha), int(max_bipartitions), enabled, notes)
        if found is None:
            break
        split, a, b = found
        splits.append(split)
        nodes = {k: v for k, v in current.nodes.items() if k != split.node}
        nodes[a.name], nodes[b.name] = a, b
        current = Fsa(current.task_name, current.object_ids, current.exemplars, current.sequences, nodes,
                      splits, True, settings, notes, current.source)
    current.notes = list(notes)
    return current


__all__ = ["semantic_split", "bipartitions", "num_bipartitions", "ks_length_test", "split_criterion", "CRITERIA"]
