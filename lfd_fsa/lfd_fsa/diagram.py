"""FSA diagrams in the style of thesis Figures 5.3/5.4: Graphviz DOT, rendered to PNG or SVG.

Nodes are labelled with the arm, the motion category and the split tags ("L3-AB"), with the
number of exemplars and their coordinate frames below; edges carry the number of observed
transitions. ``render_fsa`` always writes the ``.dot`` file beside the picture, draws with
Graphviz ``dot`` when it is on PATH, and otherwise with a layered (Sugiyama-style) layout of its
own in matplotlib: cycles broken by a depth-first search from START, longest-path layers, a few
barycentre sweeps to reduce crossings, straight arrows between neighbouring layers and curved
ones for long, backward and self transitions.
"""
from __future__ import annotations

import math
import os
import pathlib
import shutil
import subprocess
from typing import TYPE_CHECKING

from lfd_data.model import ARM_NAMES, DataError

if TYPE_CHECKING:
    from lfd_fsa.fsa import Fsa

ARM_COLOURS = ("#cfe3ff", "#ffd9c2")     # left, right
TERMINAL_COLOUR = "#e0e0e0"
SPLIT_EDGE = "#1f4e9c"


def node_label(fsa: "Fsa", name: str) -> str:
    n = fsa.node(name)
    if n.is_terminal:
        return name
    frames = ", ".join(fsa.coordinate_frames(name))
    return f"{name}\n{ARM_NAMES[n.arm]} arm, category {n.motion_category}\n{len(n.members)} ex. | {frames}"


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def fsa_to_dot(fsa: "Fsa") -> str:
    title = f"{fsa.task_name}: {'after' if fsa.is_split else 'before'} semantic splitting"
    lines = [f"digraph {_quote(fsa.task_name or 'fsa')} {{",
             f"  label={_quote(title)}; labelloc=t; rankdir=TB; fontname=\"Helvetica\";",
             "  node [fontname=\"Helvetica\", fontsize=10, style=filled];",
             "  edge [fontname=\"Helvetica\", fontsize=9];"]
    for name, n in fsa.nodes.items():
        if n.is_terminal:
            lines.append(f"  {_quote(name)} [shape=box, style=\"rounded,filled\", fillcolor=\"{TERMINAL_COLOUR}\"];")
        else:
            pen = ", penwidth=2" if n.split_tag else ""
            lines.append(f"  {_quote(name)} [label={_quote(node_label(fsa, name))}, shape=ellipse, "
                         f"fillcolor=\"{ARM_COLOURS[n.arm]}\"{pen}];")
    for (a, b), c in fsa.edges().items():
        lines.append(f"  {_quote(a)} -> {_quote(b)} [label=\"{c}\"];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def render_fsa(fsa: "Fsa", path, title: str | None = None, use_graphviz: bool | None = None) -> str:
    """Write ``path`` with suffix .dot and the picture ``path`` (.png or .svg).

    Returns "graphviz" or "matplotlib" (what drew it). ``use_graphviz=None`` uses dot when found.
    """
    path = pathlib.Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg"):
        raise DataError(f"cannot draw an FSA as {path.name}: use a .png or .svg file name")
    if path.parent and not path.parent.exists():
        raise DataError(f"cannot write {path}: folder {path.parent} does not exist")
    dot_path = path.with_suffix(".dot")
    dot_text = fsa_to_dot(fsa)
    from lfd_data.atomic import write_text, write_with

    write_text(dot_path, dot_text)  # atomic (lfd_data.atomic)
    dot_exe = shutil.which("dot")
    if use_graphviz is None:
        use_graphviz = dot_exe is not None
    if use_graphviz:
        if dot_exe is None:
            raise DataError("Graphviz 'dot' is not on PATH")
        write_with(path, lambda tmp: subprocess.run([dot_exe, f"-T{fmt}", "-o", str(tmp), str(dot_path)], check=True,
                                                    capture_output=True, timeout=60))
        return "graphviz"
    draw_matplotlib(fsa, path, title=title)
    return "matplotlib"


# ---------------------------------------------------------------------------------------------
# Layered layout
# ---------------------------------------------------------------------------------------------

def layered_layout(fsa: "Fsa") -> tuple[dict[str, tuple[float, float]], dict[tuple[str, str], list[tuple[float, float]]], set]:
    """Layered layout: node positions (x, layer), each edge's route (points in the same units,
    through one virtual point per layer it crosses) and the set of edges reversed to break cycles."""
    from lfd_fsa.fsa import END, START

    names = fsa.node_names
    edges = [e for e in fsa.edges() if e[0] != e[1]]
    succ = {n: [] for n in names}
    for a, b in edges:
        succ[a].append(b)
    # Depth-first search from START (then any unvisited node), successors in node order: back edges reversed.
    reversed_edges: set[tuple[str, str]] = set()
    state = {n: 0 for n in names}          # 0 new, 1 on stack, 2 done
    for root in [START] + names:
        if state[root]:
            continue
        stack = [(root, iter(succ[root]))]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state[nxt] == 1:
                reversed_edges.add((node, nxt))
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    oriented = [(e, (e[1], e[0]) if e in reversed_edges else e) for e in edges]   # (original, drawn downwards)
    dag = [d for _, d in oriented]
    preds = {n: [] for n in names}
    for a, b in dag:
        preds[b].append(a)
    layer: dict[str, int] = {}
    for n in _topological(names, dag):       # longest path from the sources
        layer[n] = 1 + max((layer[p] for p in preds[n]), default=-1)
    if START in layer:
        layer[START] = 0
    if END in layer:
        layer[END] = max([v for k, v in layer.items() if k != END] + [0]) + 1
    # Virtual points for edges that cross layers, so that they are routed beside the nodes.
    chains: dict[tuple[str, str], list[str]] = {}
    up: dict[str, list[str]] = {n: [] for n in names}
    down: dict[str, list[str]] = {n: [] for n in names}
    for orig, (a, b) in oriented:
        lo, hi = (a, b) if layer[a] < layer[b] else (b, a)
        chain = [lo] + [f"\x00{orig[0]}\x00{orig[1]}\x00{k}" for k in range(layer[lo] + 1, layer[hi])] + [hi]
        for k, v in enumerate(chain[1:-1], start=layer[lo] + 1):
            layer[v] = k
            up[v], down[v] = [], []
        for u, v in zip(chain[:-1], chain[1:]):
            down[u].append(v)
            up[v].append(u)
        chains[orig] = chain
    rows: dict[int, list[str]] = {}
    for n in names + [v for c in chains.values() for v in c[1:-1]]:
        rows.setdefault(layer[n], []).append(n)
    order = {n: i for r in rows.values() for i, n in enumerate(r)}
    for sweep in range(8):
        keys = sorted(rows) if sweep % 2 == 0 else sorted(rows, reverse=True)
        nb = up if sweep % 2 == 0 else down
        for k in keys:
            def bary(n: str) -> float:
                xs = [order[m] for m in nb[n]]
                return sum(xs) / len(xs) if xs else order[n]

            rows[k] = sorted(rows[k], key=lambda n: (bary(n), order[n]))
            for i, n in enumerate(rows[k]):
                order[n] = i
    allpos = {}
    for k, r in rows.items():
        for i, n in enumerate(r):
            allpos[n] = (i - (len(r) - 1) / 2.0, float(k))
    routes = {}
    for orig, chain in chains.items():
        pts = [allpos[v] for v in chain]
        routes[orig] = pts if chain[0] == orig[0] else pts[::-1]
    return {n: allpos[n] for n in names}, routes, reversed_edges


def _topological(names: list[str], dag: list[tuple[str, str]]) -> list[str]:
    indeg = {n: 0 for n in names}
    for _, b in dag:
        indeg[b] += 1
    out, ready = [], [n for n in names if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        out.append(n)
        for a, b in dag:
            if a == n:
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
    return out


def draw_matplotlib(fsa: "Fsa", path, title: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    pos, routes, reversed_edges = layered_layout(fsa)
    every = list(pos.values()) + [p for r in routes.values() for p in r]
    width = max(1.0, max(p[0] for p in every) - min(p[0] for p in every) + 1)
    layers = int(max(p[1] for p in pos.values())) + 1
    dx, dy = 3.2, 1.6                      # inches between node centres
    fig_w, fig_h = max(5.0, width * dx + 1.0), max(4.0, layers * dy + 1.0)
    fig, ax = plt.subplots(figsize=(fig_w, fig_h))
    ax.set_xlim(-fig_w / 2, fig_w / 2)
    ax.set_ylim(-(layers - 1) * dy - 0.9, 0.9)
    ax.set_aspect("equal")
    ax.axis("off")
    xy = {n: (p[0] * dx, -p[1] * dy) for n, p in pos.items()}
    half = {}
    for name, (x, y) in xy.items():
        n = fsa.node(name)
        label = node_label(fsa, name)
        w, h = (1.3, 0.45) if n.is_terminal else (2.5, 0.95)
        half[name] = (w / 2, h / 2)
        colour = TERMINAL_COLOUR if n.is_terminal else ARM_COLOURS[n.arm]
        box = FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02,rounding_size=0.2",
                             facecolor=colour, edgecolor=SPLIT_EDGE if n.split_tag else "black",
                             linewidth=2.2 if n.split_tag else 1.0, zorder=3)
        ax.add_patch(box)
        first, *rest = label.split("\n")
        ax.text(x, y + (0.18 if rest else 0), first, ha="center", va="center", fontsize=11, fontweight="bold", zorder=4)
        if rest:
            ax.text(x, y - 0.17, "\n".join(rest), ha="center", va="center", fontsize=7, zorder=4)

    def boundary(name: str, toward: tuple[float, float]) -> tuple[float, float]:
        (x, y), (hw, hh) = xy[name], half[name]
        vx, vy = toward[0] - x, toward[1] - y
        if abs(vx) < 1e-9 and abs(vy) < 1e-9:
            return x, y
        s = min(hw / abs(vx) if abs(vx) > 1e-9 else math.inf, hh / abs(vy) if abs(vy) > 1e-9 else math.inf)
        return x + vx * s, y + vy * s

    for (a, b), count in fsa.edges().items():
        if a == b:
            (x, y), hw = xy[a], half[a][0]
            arrow = FancyArrowPatch((x + hw, y + 0.15), (x + hw, y - 0.15), connectionstyle="arc3,rad=-1.6",
                                    arrowstyle="-|>", mutation_scale=12, linewidth=1.0, zorder=2)
            ax.add_patch(arrow)
            ax.text(x + hw + 0.45, y, str(count), fontsize=8, ha="left", va="center", zorder=5)
            continue
        backward = (a, b) in reversed_edges
        colour = "#b03a2e" if backward else "black"
        pts = [(p[0] * dx, -p[1] * dy) for p in routes[(a, b)]]
        if len(pts) == 2:
            start, end = boundary(a, pts[1]), boundary(b, pts[0])
            rad = 0.35 if backward and (b, a) in routes else 0.0
            ax.add_patch(FancyArrowPatch(start, end, connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                                         mutation_scale=14, linewidth=1.1, color=colour, zorder=2))
            # arc3's control point is the midpoint + rad * (dy, -dx); the curve passes half-way to it
            mx = (start[0] + end[0]) / 2 + rad * (end[1] - start[1]) / 2
            my = (start[1] + end[1]) / 2 - rad * (end[0] - start[0]) / 2
        else:
            pts = [boundary(a, pts[1])] + pts[1:-1] + [boundary(b, pts[-2])]
            xs, ys = zip(*pts[:-1])
            ax.plot(xs, ys, color=colour, linewidth=1.1, zorder=2, solid_capstyle="round")
            ax.add_patch(FancyArrowPatch(pts[-2], pts[-1], arrowstyle="-|>", mutation_scale=14, linewidth=1.1,
                                         color=colour, zorder=2, shrinkA=0))
            mx, my = pts[len(pts) // 2]
        ax.text(mx, my, str(count), fontsize=8, ha="center", va="center", zorder=5,
                bbox=dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.85))
    heading = title or f"{fsa.task_name}: {'after' if fsa.is_split else 'before'} semantic splitting"
    ax.set_title(heading, fontsize=12)
    fig.tight_layout()
    from lfd_data.atomic import write_with

    try:
        write_with(path, lambda tmp: fig.savefig(os.fspath(tmp), dpi=110))  # atomic (lfd_data.atomic)
    finally:
        plt.close(fig)
