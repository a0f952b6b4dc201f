"""Segmentation figure in the style of thesis Figure 4.4: per demonstration, a coloured bar of
motion-category labels above the plot of its dimensions, with segment boundaries marked."""
from __future__ import annotations

import numpy as np


def plot_segmentation(items: list[tuple[str, np.ndarray, np.ndarray]], path: str, title: str = "",
                      dim_names: list[str] | None = None) -> None:
    """``items``: (name, data (T, D), labels (T,)) per demonstration/arm. Writes a PNG/SVG/PDF."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    n = len(items)
    if n == 0:
        raise ValueError("nothing to plot")
    labs_all = sorted({int(x) for _, _, lab in items for x in lab if x >= 0})
    index = {l: i for i, l in enumerate(labs_all)}
    base = plt.get_cmap("tab20" if len(labs_all) > 10 else "tab10")
    colours = [(1, 1, 1, 1)] + [base(i % base.N) for i in range(max(1, len(labs_all)))]
    cmap = ListedColormap(colours)
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(4.0 * cols, 3.6 * rows))
    gs = fig.add_gridspec(2 * rows, cols, height_ratios=[1, 5] * rows, hspace=0.35)
    for k, (name, Y, lab) in enumerate(items):
        r, c = divmod(k, cols)
        lab = np.asarray(lab)
        ax_bar = fig.add_subplot(gs[2 * r, c])
        codes = np.array([0 if x < 0 else 1 + index[int(x)] for x in lab])[None, :]
        ax_bar.imshow(codes, aspect="auto", cmap=cmap, vmin=0, vmax=len(colours) - 1, interpolation="nearest")
        ax_bar.set_yticks([])
        ax_bar.set_xticks([])
        ax_bar.set_title(name, fontsize=8)
        bounds = np.flatnonzero(np.diff(lab)) + 1
        for b in bounds:
            ax_bar.axvline(b - 0.5, color="k", lw=0.6)
        starts = np.r_[0, bounds]
        for s, e in zip(starts, np.r_[bounds, len(lab)]):
            if lab[s] >= 0 and e - s >= max(3, len(lab) // 40):
                ax_bar.text((s + e - 1) / 2.0, 0, str(int(lab[s])), ha="center", va="center", fontsize=7)
        ax = fig.add_subplot(gs[2 * r + 1, c])
        Y = np.asarray(Y, float)
        for j in range(Y.shape[1]):
            ax.plot(Y[:, j], lw=0.9, label=(dim_names[j] if dim_names and j < len(dim_names) else None))
        for b in bounds:
            ax.axvline(b, color="0.3", lw=0.6, ls="--")
        ax.set_xlim(0, max(1, len(lab) - 1))
        ax.tick_params(labelsize=7)
        if k == 0 and dim_names:
            ax.legend(fontsize=6, ncol=2, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    from lfd_data.atomic import write_with

    try:
        write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"))  # atomic (lfd_data.atomic)
    finally:
        plt.close(fig)
