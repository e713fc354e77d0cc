"""A picture of one environment of the engine as an RGB array, drawn with numpy alone (no display)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dqtcp import engine

CELL_PX = 16
BACKGROUND = (245, 245, 240)
GRID = (220, 220, 214)
SENSING = (180, 205, 240)
TARGET_NONE = (200, 60, 50)
TARGET_PARTIAL = (235, 170, 40)
TARGET_K = (60, 160, 80)
UAV = (30, 60, 160)


def draw_frame(
    world: engine.World, index: int = 0, last: engine.StepResult | None = None, cell_px: int = CELL_PX
) -> NDArray[np.uint8]:
    """An (H, W, 3) uint8 frame: targets coloured by coverage degree, UAVs and their sensing disks.

    The grid's y axis points up, as in the world: row 0 of the frame is the top row of cells.
    """
    sc = world.scenario
    w, h = sc.width, sc.height
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    ys, xs = np.mgrid[0:h, 0:w]
    sensing = last.sensing[index] if last is not None else np.zeros(sc.n_uavs, dtype=bool)
    for (ux, uy), senses in zip(world.uav_pos[index], sensing):
        if senses:
            disk = (xs - ux) ** 2 + (ys - uy) ** 2 <= world.radius_sq
            img[disk] = SENSING
    degree = world.degree[index]
    for (tx, ty), c in zip(world.target_pos[index], degree):
        img[ty, tx] = TARGET_K if c >= sc.k else TARGET_PARTIAL if c >= 1 else TARGET_NONE
    for ux, uy in world.uav_pos[index]:
        img[uy, ux] = UAV
    big = np.repeat(np.repeat(img[::-1], cell_px, axis=0), cell_px, axis=1)
    big[::cell_px, :] = GRID
    big[:, ::cell_px] = GRID
    return big
