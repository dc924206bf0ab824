"""Draws docs/figures/frames.png: the world, base, TCP and site frames, seen from the side.

    python docs/figures/frames.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, Rectangle  # noqa: E402

OUT = Path(__file__).with_suffix(".png")


def frame(ax, x, z, name, down=False, colour="black", length=0.09, label_at=(0.012, -0.03)):
    """Axes x (right) and z (up, or down for a tool-aligned frame) of a frame at (x, z)."""
    sign = -1 if down else 1
    for dx, dz, axis in ((length, 0, "x"), (0, sign * length, "z")):
        ax.add_patch(FancyArrowPatch((x, z), (x + dx, z + dz), arrowstyle="-|>", mutation_scale=12, lw=1.6,
                                     color=colour, zorder=6))
        ax.text(x + dx * 1.15, z + dz * 1.15, axis, color=colour, fontsize=9, ha="center", va="center")
    ax.text(x + label_at[0], z + label_at[1], name, color=colour, fontsize=9, ha="left", va="top")


def main() -> None:
    fig, ax = plt.subplots(figsize=(8.0, 5.2), dpi=130)
    ax.add_patch(Rectangle((-0.15, -0.02), 1.2, 0.02, color="0.85"))                   # floor
    ax.add_patch(Rectangle((0.55, 0.0), 0.45, 0.30, color="0.92", ec="0.6"))           # table
    ax.add_patch(Rectangle((-0.06, 0.0), 0.12, 0.12, color="0.75"))                    # robot base
    arm = [(-0.03, 0.12), (-0.03, 0.52), (0.42, 0.66), (0.70, 0.62), (0.70, 0.55)]
    ax.plot(*zip(*arm), color="0.45", lw=9, solid_capstyle="round", zorder=2)          # arm, to the flange
    ax.add_patch(Rectangle((0.675, 0.48), 0.05, 0.07, color="0.6", zorder=3))          # gripper
    ax.add_patch(Rectangle((0.69, 0.42), 0.02, 0.08, color="tab:orange", zorder=4))    # held part
    ax.add_patch(Rectangle((0.62, 0.30), 0.16, 0.04, color="0.7", ec="0.5"))           # block
    ax.add_patch(Rectangle((0.6885, 0.31), 0.023, 0.03, color="white"))                # its hole
    frame(ax, 0.0, 0.0, "world: on the floor\nunder the base", colour="tab:blue", label_at=(0.1, 0.05))
    frame(ax, 0.0, 0.12, "base", colour="tab:gray", label_at=(0.1, 0.05))
    frame(ax, 0.70, 0.42, "tcp: centre of the held part's\nlowest face, z out of that face",
          down=True, colour="tab:red", length=0.03, label_at=(0.08, 0.06))
    frame(ax, 0.70, 0.34, "site block.hole: z up;\npose(hole).z is the TCP's\nheight above it",
          colour="tab:green", length=0.03, label_at=(0.08, -0.01))
    ax.text(0.16, 0.30, "a b c: rotations about x, y, z.\nIn a z-up site frame they are measured\nfrom the "
            "tool-aligned pose (the frame\nturned 180 deg about x): a, b, c = 0\nmeans tool pointing down.",
            fontsize=8.5, va="top", color="0.25")
    ax.set_xlim(-0.18, 1.08)
    ax.set_ylim(-0.04, 0.72)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("Frames, seen from the side (x right, z up)", fontsize=11)
    fig.tight_layout()
    fig.savefig(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
