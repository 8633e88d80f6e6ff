"""``payload-ctrl workspace --plot FILE.png``: the allowed, reachable workspace, side and top.

Batch IK over a grid; a grid point is *allowed* when at least one solution passes the travel
limits and the work region, *reachable* when IK has any solution at all.
"""

from __future__ import annotations

import argparse

import numpy as np
import numpy.typing as npt

from payload_ctrl.app.region_style import ALLOWED_STYLE, KEEP_OUT_STYLE
from payload_ctrl.extras import require_extra
from payload_ctrl.kinematics import ArmModel, WorkRegion, feasible_batch, inverse_batch
from payload_ctrl.tools.args import PLOT_SUFFIXES, number, output_file

FloatArray = npt.NDArray[np.float64]


def grid_masks(
    arm: ArmModel, region: WorkRegion, points: FloatArray
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(reachable, allowed) masks of shape (N,) for points (N, 3) in metres."""
    _, ok = inverse_batch(arm, points)
    reachable: npt.NDArray[np.bool_] = np.any(ok, axis=1)
    allowed: npt.NDArray[np.bool_] = np.any(feasible_batch(arm, region, points), axis=1)
    return reachable, allowed


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``workspace`` sub-command's options."""
    parser.add_argument(
        "--plot",
        required=True,
        type=output_file(PLOT_SUFFIXES),
        metavar="FILE.png",
        help="where to write the plot (.png, .svg or .pdf)",
    )
    parser.add_argument(
        "--step-mm", type=number(0.5, 50.0, "mm"), default=2.5, help="grid step (mm)"
    )
    parser.add_argument(
        "--top-z",
        type=number(-1.0, 1.0, "m"),
        default=0.25,
        help="height of the top-view slice (m, down)",
    )


def run(args: argparse.Namespace, arm: ArmModel, region: WorkRegion) -> int:
    """Compute the grids and write the picture; returns 0."""
    step = float(args.step_mm) / 1000.0
    require_extra("plots", "payload-ctrl workspace")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    span = arm.a1 + arm.a2 + arm.a3 + 0.02
    xs = np.arange(-span, span + step / 2, step)
    zs = np.arange(arm.d1 - span, arm.d1 + span + step / 2, step)
    gx, gz = np.meshgrid(xs, zs)
    side = np.column_stack([gx.ravel(), np.zeros(gx.size), gz.ravel()])
    gy_x, gy_y = np.meshgrid(xs, xs)
    top = np.column_stack([gy_x.ravel(), gy_y.ravel(), np.full(gy_x.size, args.top_z)])

    fig, (ax_side, ax_top) = plt.subplots(1, 2, figsize=(12, 6))
    for ax, pts, shape, (i, j), title in (
        (ax_side, side, gx.shape, (0, 2), "side view (y = 0): X forward, Z down"),
        (ax_top, top, gy_x.shape, (0, 1), f"top view (z = {args.top_z:.3f} m): X forward, Y right"),
    ):
        reach, allowed = grid_masks(arm, region, pts)
        image = reach.astype(float) + allowed.astype(float)
        extent = (pts[:, i].min(), pts[:, i].max(), pts[:, j].min(), pts[:, j].max())
        ax.imshow(
            image.reshape(shape),
            origin="lower",
            extent=extent,
            cmap="Blues",
            vmin=0,
            vmax=2.2,
            interpolation="nearest",
        )
        for box, style in [(b, ALLOWED_STYLE) for b in region.allowed] + [
            (b, KEEP_OUT_STYLE) for b in region.keep_out
        ]:
            kind = "allowed" if style is ALLOWED_STYLE else "keep-out"
            ax.add_patch(
                Rectangle(
                    (box.lo[i], box.lo[j]),
                    box.hi[i] - box.lo[i],
                    box.hi[j] - box.lo[j],
                    fill=False,
                    label=f"{kind} {box.name}",
                    **style,
                )
            )
        ax.plot([0.0], [0.0], "k+", markersize=12)
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)" if j == 2 else "y (m)")
        ax.set_aspect("equal")
        if j == 2:
            ax.invert_yaxis()  # Z down, as on the vehicle
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("workspace: light = reachable, dark = reachable and allowed (limits + region)")
    fig.tight_layout()
    fig.savefig(args.plot, dpi=110)
    plt.close(fig)
    print(f"wrote {args.plot}")
    return 0
