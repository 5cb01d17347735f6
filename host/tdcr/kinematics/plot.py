"""Figures for kinematics: the 3D workspace cloud (like the seed's Fig. 5) and backbone shapes."""

from __future__ import annotations

import pathlib
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only: no display on robots' computers or CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_workspace(tips: np.ndarray, path: str | pathlib.Path, title: str) -> None:
    """Scatter of tip positions in 3D, coloured by height, saved to `path` (format from suffix)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    points = ax.scatter(tips[:, 0], tips[:, 1], tips[:, 2], c=tips[:, 2], s=1.5, cmap="viridis")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    span = (tips.max(axis=0) - tips.min(axis=0)).max() / 2
    centre = (tips.max(axis=0) + tips.min(axis=0)) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - span, c + span)  # equal scale on every axis: the shape is the point
    fig.colorbar(points, ax=ax, shrink=0.6, label="z (m)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_planar_shapes(
    shapes: Sequence[np.ndarray], labels: Sequence[str], path: str | pathlib.Path, title: str
) -> None:
    """Backbones (each (K, 3)) drawn in the x-z plane with their tip path, saved to `path`."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for shape, label in zip(shapes, labels):
        ax.plot(shape[:, 0], shape[:, 2], lw=1.5, label=label)
    tips = np.array([shape[-1] for shape in shapes])
    ax.plot(tips[:, 0], tips[:, 2], "k.--", lw=0.8, label="tip path")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)
