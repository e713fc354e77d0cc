"""One renderer for every environment: the grid, targets by coverage degree, UAVs, sensing disks, trails.

Frames are drawn with Pillow (which matplotlib already brings), so ``rgb_array``, GIFs and PNG stills need
nothing more than a plain install and no display. Only ``human`` mode and ``dqtcp render --live`` open a
window, with pygame, imported here only when a window is first shown.
"""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import DqtcpError
from dqtcp.files import atomic_save
from dqtcp.world import engine

BACKGROUND = (247, 247, 242)
GRID = (222, 222, 214)
HEADER = (40, 44, 52)
HEADER_TEXT = (240, 240, 240)
TARGET_NONE = (205, 55, 45)
TARGET_PARTIAL = (235, 165, 30)
TARGET_K = (40, 160, 80)
DISK_SCAN = (70, 120, 220, 70)
DISK_IDLE = (120, 120, 120)
NO_FLY = (190, 190, 184)
NO_FLY_HATCH = (150, 150, 144)
CHARGER = (250, 215, 90)
BATTERY_OK = (60, 170, 90)
BATTERY_LOW = (210, 60, 50)
LOST = (110, 110, 110)
UAV_COLOURS = ((30, 70, 170), (150, 40, 150), (10, 130, 140), (120, 80, 30), (60, 60, 60), (190, 60, 110))
HEADER_PX = 30
LEGEND_ROW_PX = 18
"""Height of one row of the legend under the grid."""


def _pygame() -> Any:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise DqtcpError(
            f"a live window needs pygame: {INSTALL_RENDER} (GIFs and PNG stills need nothing more)"
        ) from None
    return pygame


INSTALL_RENDER = "pip install pygame>=2.5 (or, from a clone, pip install -e '.[render]' torch==2.13.0)"
"""How to get pygame, in words that work from a clone and from a wheel (dqtcp is not on the index)."""


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow before 10.1 has one bitmap size
        return ImageFont.load_default()


def target_colour(degree: int, k: int) -> tuple[int, int, int]:
    """A target's colour: k-covered, covered by fewer than k, or not covered."""
    return TARGET_K if degree >= k else TARGET_PARTIAL if degree >= 1 else TARGET_NONE


class Renderer:
    """Draws environment ``index`` of an engine batch; keeps each UAV's last cells as a trail.

    Args:
        cell_px: pixels per cell.
        trail: how many past cells of each UAV to draw.
    """

    def __init__(self, cell_px: int = 24, trail: int = 8) -> None:
        self.cell_px = cell_px
        self.trail = trail
        self.font = _font(16)
        self.small = _font(max(10, cell_px // 2))
        self.legend_font = _font(12)
        self.trails: list[deque[tuple[int, int]]] = []
        self._seen: tuple[int, int] | None = None
        self._window: Any = None
        self._clock: Any = None

    def size(self, world: engine.World) -> tuple[int, int]:
        """Frame width and height in pixels: the header, the grid and the legend's rows."""
        width = world.scenario.width * self.cell_px
        rows = len(self._legend_rows(world.scenario, width))
        return width, HEADER_PX + world.scenario.height * self.cell_px + rows * LEGEND_ROW_PX

    def _legend(self, sc: Any) -> list[tuple[str, tuple[int, ...], str]]:
        """(shape, colour, words) of each key: targets by coverage, UAVs, sensing disks, what digits mean."""
        keys: list[tuple[str, tuple[int, ...], str]] = [
            ("square", TARGET_K, f"{sc.k}-covered"),
            ("square", TARGET_PARTIAL, "covered by 1 UAV" if sc.k == 2 else f"covered by 1 to {sc.k - 1} UAVs")
            if sc.k > 1
            else ("", (), ""),
            ("square", TARGET_NONE, "not covered"),
            ("disk", UAV_COLOURS[0], "UAV (its number)" if sc.n_uavs > 1 else "UAV"),
            ("ring", DISK_SCAN[:3], "sensing range"),
        ]
        if sc.k > 1:
            keys.append(("text", (60, 60, 60), "digit on a target: UAVs covering it"))
        if sc.energy:
            keys.append(("charger", CHARGER, "charging cell"))
        return [key for key in keys if key[0]]

    def _legend_rows(self, sc: Any, width: int) -> list[list[tuple[str, tuple[int, ...], str]]]:
        """The legend's keys laid out in rows that fit ``width``."""
        rows: list[list[tuple[str, tuple[int, ...], str]]] = [[]]
        used = 6
        for key in self._legend(sc):
            span = 14 + int(self.legend_font.getlength(key[2])) + 12
            if rows[-1] and used + span > width:
                rows.append([])
                used = 6
            rows[-1].append(key)
            used += span
        return rows

    def _centre(self, cell: NDArray[np.int64] | tuple[int, int], height: int) -> tuple[int, int]:
        c = self.cell_px
        return int(cell[0]) * c + c // 2, HEADER_PX + (height - 1 - int(cell[1])) * c + c // 2

    def _track(self, world: engine.World, index: int) -> None:
        t = int(world.t[index])
        if t == 0 or len(self.trails) != world.scenario.n_uavs or (self._seen is not None and t < self._seen[1]):
            self.trails = [deque(maxlen=self.trail) for _ in range(world.scenario.n_uavs)]
        if self._seen != (index, t):
            for trail, cell in zip(self.trails, world.uav_pos[index]):
                trail.append((int(cell[0]), int(cell[1])))
        self._seen = (index, t)

    def draw(self, world: engine.World, index: int = 0, last: engine.StepResult | None = None) -> NDArray[np.uint8]:
        """An (H, W, 3) uint8 frame of environment ``index``; ``last`` says who sensed this step."""
        from PIL import Image, ImageDraw

        sc = world.scenario
        self._track(world, index)
        w, h = self.size(world)
        c = self.cell_px
        image = Image.new("RGB", (w, h), BACKGROUND)
        pen = ImageDraw.Draw(image)
        for x in range(sc.width + 1):
            pen.line([(x * c, HEADER_PX), (x * c, h)], fill=GRID)
        for y in range(sc.height + 1):
            pen.line([(0, HEADER_PX + y * c), (w, HEADER_PX + y * c)], fill=GRID)
        if sc.no_fly_mask is not None:
            for x, y in zip(*np.nonzero(sc.no_fly_mask)):
                left, top = int(x) * c, HEADER_PX + (sc.height - 1 - int(y)) * c
                pen.rectangle([left, top, left + c - 1, top + c - 1], fill=NO_FLY)
                pen.line([(left, top + c - 1), (left + c - 1, top)], fill=NO_FLY_HATCH)
        if sc.energy:
            for cell in sc.charger_cells:
                x0, y0 = self._centre(cell, sc.height)
                pen.rectangle(
                    [x0 - c // 2 + 1, y0 - c // 2 + 1, x0 + c // 2 - 2, y0 + c // 2 - 2], outline=CHARGER, width=2
                )

        sensing = last.sensing[index] if last is not None else np.zeros(sc.n_uavs, dtype=bool)
        disks = Image.new("RGBA", (w, h), (0, 0, 0, 0))
        veil = ImageDraw.Draw(disks)
        radius = round(sc.radius * c)
        for cell, senses in zip(world.uav_pos[index], sensing):
            x0, y0 = self._centre(cell, sc.height)
            box = [x0 - radius, y0 - radius, x0 + radius, y0 + radius]
            if senses:
                veil.ellipse(box, fill=DISK_SCAN)
            else:
                veil.ellipse(box, outline=(*DISK_IDLE, 110), width=1)
        image = Image.alpha_composite(image.convert("RGBA"), disks).convert("RGB")
        pen = ImageDraw.Draw(image)

        for i, trail in enumerate(self.trails):
            points = [self._centre(cell, sc.height) for cell in trail]
            if len(points) > 1:
                pen.line(points, fill=UAV_COLOURS[i % len(UAV_COLOURS)], width=max(1, c // 8), joint="curve")

        for cell, degree in zip(world.target_pos[index], world.degree[index]):
            x0, y0 = self._centre(cell, sc.height)
            half = c // 3
            pen.rectangle([x0 - half, y0 - half, x0 + half - 1, y0 + half - 1], fill=target_colour(int(degree), sc.k))
            if sc.k > 1 and degree > 0:
                pen.text((x0, y0), str(int(degree)), fill=(255, 255, 255), font=self.small, anchor="mm")

        for i, cell in enumerate(world.uav_pos[index]):
            x0, y0 = self._centre(cell, sc.height)
            lost = bool(world.lost[index, i])
            r = c // 2 - 2
            pen.ellipse([x0 - r, y0 - r, x0 + r, y0 + r], fill=LOST if lost else UAV_COLOURS[i % len(UAV_COLOURS)])
            if sc.n_uavs > 1:
                pen.text((x0, y0), "x" if lost else str(i), fill=(255, 255, 255), font=self.small, anchor="mm")
            if sc.energy:
                level = float(world.battery[index, i] / sc.battery)
                left, top = x0 - c // 2 + 2, y0 - c // 2 - 1
                pen.rectangle([left, top, left + c - 5, top + 2], fill=(60, 60, 60))
                if level > 0:
                    fill = BATTERY_OK if level > 0.3 else BATTERY_LOW
                    pen.rectangle([left, top, left + max(0, round((c - 4) * level) - 1), top + 2], fill=fill)

        pen.rectangle([0, 0, w - 1, HEADER_PX - 1], fill=HEADER)
        parts = [
            f"step {int(world.t[index])}/{sc.max_steps}   return {world.ep_return[index]:g}   "
            f"{sc.k}-coverage {100 * world.last_kcov[index]:.0f}%"
        ]
        if sc.energy:
            parts.append(f"energy {world.ep_energy[index]:.0f}   lost {int(world.lost[index].sum())}")
        text = "   ".join(parts)
        if self.font.getlength(text) <= w - 16:
            pen.text((8, HEADER_PX // 2), text, fill=HEADER_TEXT, font=self.font, anchor="lm")
        elif self.legend_font.getlength(text) <= w - 16 or len(parts) == 1:  # a narrow grid: a smaller font
            pen.text((8, HEADER_PX // 2), text, fill=HEADER_TEXT, font=self.legend_font, anchor="lm")
        else:  # narrower still: two lines
            for line, part in enumerate(parts):
                y = HEADER_PX // 4 + 1 + line * (HEADER_PX // 2)
                pen.text((8, y), part, fill=HEADER_TEXT, font=self.legend_font, anchor="lm")
        top = HEADER_PX + sc.height * c
        for r, row in enumerate(self._legend_rows(sc, w)):
            x, y = 6, top + r * LEGEND_ROW_PX + LEGEND_ROW_PX // 2
            for shape, colour, words in row:
                box = [x, y - 5, x + 9, y + 4]
                if shape == "square":
                    pen.rectangle(box, fill=colour)
                elif shape == "disk":
                    pen.ellipse(box, fill=colour)
                elif shape == "ring":
                    pen.ellipse(box, outline=colour, width=2)
                elif shape == "charger":
                    pen.rectangle(box, outline=colour, width=2)
                pen.text((x + 14, y), words, fill=(60, 60, 60), font=self.legend_font, anchor="lm")
                x += 14 + int(self.legend_font.getlength(words)) + 12
        return np.asarray(image, dtype=np.uint8).copy()

    def show(self, frame: NDArray[np.uint8], fps: float) -> None:
        """Put a frame in a window (opened on first use) and keep it at ``fps``."""
        pg = _pygame()
        if self._window is None:
            try:
                pg.display.init()
                self._window = pg.display.set_mode((frame.shape[1], frame.shape[0]))
            except pg.error as exc:
                raise DqtcpError(
                    f"no display for a window ({exc}); write a GIF instead (rgb_array, or drop --live)"
                ) from None
            pg.display.set_caption("dqtcp")
            self._clock = pg.time.Clock()
        pg.event.pump()
        self._window.blit(pg.surfarray.make_surface(frame.transpose(1, 0, 2)), (0, 0))
        pg.display.flip()
        self._clock.tick(fps)

    def close(self) -> None:
        """Close the window, if one was opened."""
        if self._window is not None:
            _pygame().display.quit()
            self._window = None


RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 6


class RenderSlot:
    """What an environment needs to render: its mode, a renderer made on first use, and a window."""

    def __init__(self, mode: str | None, fps: float) -> None:
        if mode is not None and mode not in RENDER_MODES:
            raise DqtcpError(f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {mode!r}")
        self.mode = mode
        self.fps = fps
        self._renderer: Renderer | None = None

    def __call__(self, world: engine.World, last: engine.StepResult | None) -> NDArray[np.uint8] | None:
        """The frame (``rgb_array``), or None after showing it (``human``) or with no mode."""
        if self.mode is None:
            return None
        if self._renderer is None:
            self._renderer = Renderer()
        frame = self._renderer.draw(world, 0, last)
        if self.mode == "human":
            self._renderer.show(frame, self.fps)
            return None
        return frame

    def close(self) -> None:
        """Close any window."""
        if self._renderer is not None:
            self._renderer.close()


def headless() -> None:
    """Let pygame draw with no screen (tests, CI, servers)."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


def record(
    world: engine.World,
    policy: Any,
    episodes: int,
    renderer: Renderer | None = None,
    live: bool = False,
    fps: float = RENDER_FPS,
) -> list[NDArray[np.uint8]]:
    """Frames of ``episodes`` whole episodes of ``policy`` in a batch-of-one world (shown live if asked)."""
    from dqtcp.world.observation import observe

    if world.batch != 1:
        raise ValueError("record takes a world of one environment")
    renderer = renderer or Renderer()
    frames: list[NDArray[np.uint8]] = []
    for _ in range(episodes):
        world.reset()
        last: engine.StepResult | None = None
        while True:
            frame = renderer.draw(world, 0, last)
            frames.append(frame)
            if live:
                renderer.show(frame, fps)
            if last is not None and last.done[0]:
                break
            last = world.step(policy.act(observe(world), world.view()))
    return frames


def write_gif(frames: list[NDArray[np.uint8]], path: os.PathLike[str] | str, fps: float = RENDER_FPS) -> None:
    """Write frames as a looping GIF (Pillow, which matplotlib already brings)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    atomic_save(
        Path(path),
        lambda fh: images[0].save(
            fh, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0, optimize=True
        ),
    )


def write_png(frame: NDArray[np.uint8], path: os.PathLike[str] | str) -> None:
    """Write one frame as a PNG still (for a paper's figure of the grid)."""
    from PIL import Image

    atomic_save(Path(path), lambda fh: Image.fromarray(frame).save(fh, format="PNG"))
