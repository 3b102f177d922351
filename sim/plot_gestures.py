"""Draw a lesson's gestures: recorded joint curves of a few variants, and their hand paths in 3-D.

A picture to check by eye that the actions differ from each other and that the variants of one
action differ, a little, from each other. Drawn from the lesson's data (default Table I):
``python -m cil.sim.plot_gestures [--lesson FILE] --out docs/gestures.png``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from cil.behaviours.gestures import draw_variation, hand_path  # noqa: E402
from cil.behaviours.lesson import DEFAULT_LESSON_PATH, Lesson, load_lesson  # noqa: E402
from cil.sim.nao import NaoSim  # noqa: E402
from cil.sim.nao_model import PERCEIVED_JOINTS  # noqa: E402
from cil.sim.recording import DEFAULT_RATE_HZ, demo_rng, record_demonstration  # noqa: E402

JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
VARIANT_STYLES = ("-", "--", ":", "-.")
DPI = 72


def plot_gestures(out: Path, lesson: Lesson, variants: int = 4, seed: int = 0, rate_hz: float = DEFAULT_RATE_HZ) -> Path:
    """Record ``variants`` demonstrations of each action of ``lesson`` and draw them into one PNG."""
    actions = lesson.actions
    fig = plt.figure(figsize=(13, 3.0 * len(actions)))
    grid = fig.add_gridspec(len(actions), 2, width_ratios=(2.2, 1.0))
    with NaoSim() as sim:
        for row, action in enumerate(actions):
            joints_ax = fig.add_subplot(grid[row, 0])
            path_ax = fig.add_subplot(grid[row, 1], projection="3d")
            gesture = lesson.gesture_of(action)
            for k in range(variants):
                variation = draw_variation(gesture, demo_rng(seed, action, k), lesson.variation)
                q = record_demonstration(sim, gesture, variation, rate_hz, lesson.variation)
                t = np.arange(len(q)) / rate_hz
                style = VARIANT_STYLES[k % len(VARIANT_STYLES)]
                for j, name in enumerate(PERCEIVED_JOINTS):
                    joints_ax.plot(t, q[:, j], style, color=JOINT_COLOURS[j], lw=1.2, label=name if k == 0 else None)
                path = hand_path(gesture, variation, rate_hz)
                path_ax.plot(path[:, 0], path[:, 1], path[:, 2], style, lw=1.0)
                path_ax.scatter(*path[0], s=8, color="black")
            joints_ax.set_title(f"{action}: perceived joints, {variants} variants", fontsize=10, loc="left")
            joints_ax.set_ylabel("rad")
            joints_ax.set_ylim(-2.2, 2.2)
            joints_ax.grid(alpha=0.3)
            if row == 0:
                joints_ax.legend(loc="upper right", fontsize=8, ncol=4)
            if row == len(actions) - 1:
                joints_ax.set_xlabel("s")
            path_ax.set_title("hand path, torso frame (m)", fontsize=9)
            path_ax.set_xlim(0.0, 0.22)
            path_ax.set_ylim(-0.28, 0.06)
            path_ax.set_zlim(-0.06, 0.32)
            path_ax.set_xlabel("x fwd", fontsize=7)
            path_ax.set_ylabel("y left", fontsize=7)
            path_ax.set_zlabel("z up", fontsize=7)
            path_ax.tick_params(labelsize=6)
            path_ax.view_init(elev=15, azim=-150)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lesson", type=Path, default=DEFAULT_LESSON_PATH, help="default: Table I")
    parser.add_argument("--out", type=Path, default=Path("docs/gestures.png"))
    parser.add_argument("--variants", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(f"wrote {plot_gestures(args.out, load_lesson(args.lesson), args.variants, args.seed)}")


if __name__ == "__main__":
    main()
