"""Figures of the paper, reproduced from the float reference."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from impctl.reference import mobility, planar
from impctl.reference.impedance import Obstacle, Stiffness
from matplotlib.patches import Ellipse


def save_with_legend(fig, handles: list, path: Path, dpi: int, top: float = 0.95,
                     ncol: int | None = None) -> Path:
    """A figure with its legend across its top (``ncol`` entries a row, all in one by
    default; the plot area below ``top``), saved to ``path`` (folders made) and closed."""
    fig.legend(handles=handles, loc="upper center", ncol=ncol or len(handles), fontsize=8,
               frameon=False)
    return save(fig, path, dpi, rect=(0, 0, 1, top))


def save(fig, path: Path, dpi: int = 110, rect: tuple | None = None) -> Path:
    """``fig`` laid out (within ``rect``), saved to ``path`` (folders made) and closed."""
    fig.tight_layout(**({"rect": rect} if rect else {}))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


LENGTHS = np.array([1.0, 2.0, 3.0])
DENSITY = 1.0
END_POINT = np.array([2.5, 3.0])


def _draw_linkage(ax, q: np.ndarray, scale: float) -> None:
    pts = planar.joints(LENGTHS, q)
    ax.plot(pts[:, 0], pts[:, 1], "-o", color="k", lw=2, ms=4)
    g = mobility.gyration(mobility.planar_mobility(LENGTHS, DENSITY, q))
    axes = g.semi_axes * scale
    angle = np.degrees(np.arctan2(g.eigenvectors[1, 0], g.eigenvectors[0, 0]))
    ax.add_patch(
        Ellipse(pts[-1], 2 * axes[0], 2 * axes[1], angle=angle, fill=False, color="C0", lw=2)
    )
    ax.set_aspect("equal")
    ax.set_xlim(-1.5, 6.0)
    ax.set_ylim(-3.5, 5.0)
    ax.grid(alpha=0.3)


def figure1(out: Path) -> list[Path]:
    """Figure 1(a–d): the ellipse of gyration, and three configurations of the 1:2:3 linkage
    reaching one end point, each with its ellipse (semi-axes ∝ 1/√λ of W)."""
    family = mobility.self_motion(LENGTHS, END_POINT, np.linspace(-np.pi, np.pi, 7201))
    valid = family[~np.isnan(family[:, 0])]
    picks = [valid[len(valid) // 6], valid[len(valid) // 2], valid[5 * len(valid) // 6]]
    best, _ = mobility.best_configuration(LENGTHS, DENSITY, END_POINT, [1.0, 0.0])
    scale = 0.35
    fig, axs = plt.subplots(1, 4, figsize=(16, 4.5))
    ax = axs[0]
    w = mobility.planar_mobility(LENGTHS, DENSITY, best)
    g = mobility.gyration(w)
    axes = g.semi_axes
    angle = np.degrees(np.arctan2(g.eigenvectors[1, 0], g.eigenvectors[0, 0]))
    ax.add_patch(Ellipse((0, 0), 2 * axes[0], 2 * axes[1], angle=angle, fill=False, lw=2))
    for i in range(2):
        v = g.eigenvectors[:, i] * axes[i]
        ax.annotate("", v, (0, 0), arrowprops={"arrowstyle": "->"})
        ax.text(*(v * 1.08), f"λ{i + 1}={g.eigenvalues[i]:.3f}/kg", fontsize=8)
    lim = 1.2 * max(axes)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_title("(a) ellipse of gyration of W")
    for ax, q, label in zip(axs[1:], picks, "bcd", strict=True):
        _draw_linkage(ax, q, scale)
        ax.set_title(f"({label}) q = " + ", ".join(f"{np.degrees(a):.0f}°" for a in q))
    fig.suptitle("1:2:3 linkage of uniform rods, end point fixed at (2.5, 3.0)")
    return [save(fig, out / "figure1.png")]


def figure2(out: Path) -> list[Path]:
    """Figure 2(a–c): target valley, obstacle hill, and their sum as isopotential contours."""
    target = np.array([0.5, 0.0, 1.0])
    valley = Stiffness(np.diag([400.0, 400.0, 400.0]), target, error_limit=0.08)
    hill = Obstacle(np.array([0.72, 0.0, 0.72]), 0.27, 60.0)
    xs = np.linspace(0.3, 1.1, 161)
    zs = np.linspace(0.4, 1.2, 161)
    grid = np.array([[[x, 0.0, z] for x in xs] for z in zs])
    u_valley = np.vectorize(lambda i, j: valley.potential(grid[i, j]))(
        *np.indices(grid.shape[:2])
    )
    u_hill = np.vectorize(lambda i, j: hill.potential(grid[i, j]))(*np.indices(grid.shape[:2]))
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, u, title in zip(
        axs,
        (u_valley, u_hill, u_valley + u_hill),
        ("(a) target valley", "(b) obstacle hill", "(c) sum: one impedance command"),
        strict=True,
    ):
        cs = ax.contour(xs, zs, u, levels=18, cmap="viridis")
        ax.clabel(cs, fontsize=6, fmt="%.1f")
        ax.plot(*target[[0, 2]], "k+", ms=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_title(title)
    fig.suptitle("Isopotential contours (J) in the vertical plane y = 0")
    return [save(fig, out / "figure2.png")]


def figure3_plot(traj, scenario, path: Path, interval_s: float = 0.1) -> Path:
    """Figure 3: end-point and invader positions every ``interval_s`` in the vertical plane
    y = 0, drawn as circles of their radii, with the start, the target and the path."""
    t = np.asarray(traj.t)
    x = np.asarray(traj.x)
    marks = sorted({int(np.argmin(np.abs(t - s))) for s in np.arange(0.0, t[-1] + 1e-9,
                                                                       interval_s)})
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    ax.plot(x[:, 0], x[:, 2], "-", color="C0", lw=0.8, alpha=0.6)
    for k in marks:
        ax.add_patch(plt.Circle((x[k, 0], x[k, 2]), scenario.effector_radius, fill=False,
                                color="C0", lw=1))
        inv = traj.invader[k]
        if inv is not None:
            ax.add_patch(plt.Circle((inv[0], inv[2]), scenario.invader.radius, fill=False,
                                    color="C3", lw=1))
    target = scenario.equilibrium_at(t[-1])
    ax.plot(*x[0, [0, 2]], "ks", ms=6, label="start")
    ax.plot(*target[[0, 2]], "k+", ms=12, mew=2, label="target X0")
    ax.plot([], [], "o", mfc="none", color="C0", label="end point")
    ax.plot([], [], "o", mfc="none", color="C3", label="invader")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"Target acquisition with an invader, every {interval_s * 1000:.0f} ms")
    return save(fig, path)
