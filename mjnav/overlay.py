"""What a person needs to read a frame, drawn with Pillow over the rendered image: simulated time,
a scale bar, a legend, each goal as a dot in its robot's colour above everything, and (optionally)
robot names.

Goals, scale bar and legend only move with the camera: they are drawn once per camera view and
blended onto every frame (their pixels only); each name is drawn once and pasted where its robot is;
the time is drawn per frame into its corner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

GOAL_DOT_PX = 5  # radius of a goal marker
FONT_PX = 13
MARGIN_PX = 6
SCALE_BAR_FRACTION = 0.18  # of the frame width, rounded down to 1, 2 or 5 x 10^k m
PANEL = (255, 255, 255, 190)  # backdrop of the text panels
INK = (20, 20, 20, 255)
MOVER_INK = (140, 140, 153, 255)  # compose.MOVER_RGBA


@lru_cache(maxsize=4)
def font(size: int = FONT_PX) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


@dataclass(frozen=True)
class Projection:
    """World points to pixels through the camera MuJoCo rendered the frame with (top-down or tracking)."""

    pos: tuple[float, ...]
    forward: tuple[float, ...]
    up: tuple[float, ...]
    center: float
    bottom: float
    top: float
    near: float
    orthographic: bool
    width: int
    height: int

    @classmethod
    def of(cls, scene: mujoco.MjvScene, width: int, height: int) -> Projection:
        cam = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])  # the two eyes are ipd apart
        return cls(tuple(cam.pos), tuple(cam.forward), tuple(cam.up), float(cam.frustum_center),
                   float(cam.frustum_bottom), float(cam.frustum_top), float(cam.frustum_near),
                   bool(cam.orthographic), width, height)

    @property
    def pixels_per_unit(self) -> float:
        """Pixels per unit of the near plane (per metre for an orthographic camera)."""
        return self.height / (self.top - self.bottom)

    def pixels(self, points: np.ndarray) -> np.ndarray:
        """(k, 2) pixel column, row of (k, 2) ground points (z = 0) or (k, 3) points."""
        points = np.asarray(points, float).reshape(len(points), -1)
        if points.shape[1] == 2:
            points = np.column_stack([points, np.zeros(len(points))])
        forward, up = np.array(self.forward), np.array(self.up)
        right = np.cross(forward, up)
        rel = points - np.array(self.pos)
        x, y = rel @ right, rel @ up
        if not self.orthographic:
            depth = np.maximum(rel @ forward, 1e-9)
            x, y = x * self.near / depth, y * self.near / depth
        scale = self.pixels_per_unit
        column = self.width / 2 + (x - self.center) * scale
        row = self.height / 2 - (y - (self.top + self.bottom) / 2) * scale
        return np.column_stack([column, row])

    def metres_to_pixels(self) -> float:
        """Pixels per metre on the floor at the centre of the view."""
        if self.orthographic:
            return self.pixels_per_unit
        forward = np.array(self.forward)
        depth = -self.pos[2] / forward[2] if forward[2] < 0 else 1.0
        return self.pixels_per_unit * self.near / max(depth, 1e-9)


def ortho_fovy(model: mujoco.MjModel, height: float, distance: float) -> float:
    """The `vis.global_.fovy` with which an orthographic free camera `distance` from its lookat point
    sees `height` (m) from the bottom to the top of the frame, as the running MuJoCo reads fovy.

    Up to 4.0 MuJoCo takes it as that height; from 4.1 as an angle in degrees, the height being the
    perspective one at the lookat point, 2 distance tan(fovy / 2). `mjv_cameraFrustum` tells which:
    only with the angle does the height depend on the distance.
    """
    cam = mujoco.MjvCamera()
    cam.orthographic = 1
    zver, zhor, zclip = (np.zeros(2, np.float32) for _ in range(3))

    def half_height(at: float) -> float:
        cam.distance = at
        mujoco.mjv_cameraFrustum(zver, zhor, zclip, model, cam)
        return float(zver[0])

    if half_height(1.0) == half_height(2.0):
        return height
    return math.degrees(2 * math.atan(height / (2 * distance)))


class Overlay:
    """Draws time, scale bar, legend, goal dots and (optionally) names onto frames."""

    def __init__(self, names: Sequence[str], colors: Sequence[tuple[float, float, float]], goals: np.ndarray,
                 body_radius: np.ndarray, labels: bool, movers: bool) -> None:
        self.names, self.goals, self.body_radius = list(names), np.asarray(goals, float), body_radius
        self.colors = [tuple(round(255 * c) for c in rgb) for rgb in colors]
        self.labels, self.movers = labels, movers
        self._static: tuple[Projection, Sprite] | None = None

    def draw(self, frame: np.ndarray, time: float, view: Projection, positions: np.ndarray) -> np.ndarray:
        """`frame` with the overlay drawn into it (in place)."""
        self._layer(view).blend(frame)
        if self.labels:
            image = Image.fromarray(frame)
            self._names(image, view, positions)
            frame[:] = np.asarray(image)
        _time_panel(frame, time)
        return frame

    def _layer(self, view: Projection) -> Sprite:
        if self._static is None or self._static[0] != view:
            self._static = (view, Sprite.of(self._draw_static(view)))
        return self._static[1]

    def _draw_static(self, view: Projection) -> Image.Image:
        layer = Image.new("RGBA", (view.width, view.height), (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        r = GOAL_DOT_PX
        for (u, v), color in zip(view.pixels(self.goals), self.colors, strict=True):
            draw.ellipse((u - r, v - r, u + r, v + r), fill=(*color, 255), outline=INK, width=1)
        _scale_bar(draw, view)
        self._legend(draw, view)
        return layer

    def _legend(self, draw: ImageDraw.ImageDraw, view: Projection) -> None:
        entries = [("goal (robot's colour)", "dot"), ("trail (last seconds)", "line")]
        if self.movers:
            entries.append(("mover", "box"))
        size = font().getbbox("Mg")[3]
        width = max(int(draw.textlength(text, font=font())) for text, _ in entries) + size + 3 * MARGIN_PX
        height = len(entries) * (size + 4) + 2 * MARGIN_PX
        x0, y0 = view.width - width - MARGIN_PX, view.height - height - MARGIN_PX
        draw.rectangle((x0, y0, x0 + width, y0 + height), fill=PANEL)
        for k, (text, glyph) in enumerate(entries):
            gx, gy = x0 + MARGIN_PX, y0 + MARGIN_PX + k * (size + 4)
            box = (gx, gy + 1, gx + size - 2, gy + size - 1)
            if glyph == "dot":
                draw.ellipse(box, fill=(*self.colors[0], 255) if self.colors else INK, outline=INK)
            elif glyph == "line":
                draw.line((gx, gy + size // 2, gx + size - 2, gy + size // 2), fill=INK, width=2)
            else:
                draw.rectangle(box, fill=MOVER_INK)
            draw.text((gx + size + MARGIN_PX, gy), text, fill=INK, font=font())

    def _names(self, image: Image.Image, view: Projection, positions: np.ndarray) -> None:
        offset = self.body_radius * view.metres_to_pixels() + 2
        for (u, v), name, dx in zip(view.pixels(positions), self.names, offset, strict=True):
            sprite = _label(name)
            image.paste(sprite, (round(u + dx), round(v - dx - sprite.height)), sprite)


@lru_cache(maxsize=4096)
def _label(name: str) -> Image.Image:
    """A robot's name, dark on a white outline, drawn once and pasted on every frame."""
    halo = 2
    left, top, right, bottom = font().getbbox(name, stroke_width=halo)
    sprite = Image.new("RGBA", (math.ceil(right - left), math.ceil(bottom - top)), (0, 0, 0, 0))
    ImageDraw.Draw(sprite).text((-left, -top), name, fill=INK, font=font(), stroke_width=halo,
                                stroke_fill=(255, 255, 255, 255))
    return sprite


@dataclass(frozen=True)
class Sprite:
    """The drawn pixels of an RGBA layer only, to blend onto frames without touching the rest."""

    rows: np.ndarray
    columns: np.ndarray
    color: np.ndarray  # (k, 3) float32
    alpha: np.ndarray  # (k, 1) float32, 0-1

    @classmethod
    def of(cls, layer: Image.Image) -> Sprite:
        pixels = np.asarray(layer)
        rows, columns = np.nonzero(pixels[..., 3])
        drawn = pixels[rows, columns].astype(np.float32)
        return cls(rows, columns, drawn[:, :3], drawn[:, 3:] / 255)

    def blend(self, frame: np.ndarray) -> None:
        under = frame[self.rows, self.columns].astype(np.float32)
        frame[self.rows, self.columns] = (under + self.alpha * (self.color - under) + 0.5).astype(np.uint8)


def _time_panel(frame: np.ndarray, time: float) -> None:
    """The simulated time in the top-left corner, drawn into that corner only."""
    text = f"t = {time:6.2f} s"
    left, top, right, bottom = font().getbbox(text)
    height, width = min(bottom + 2 * MARGIN_PX, frame.shape[0]), min(right + 2 * MARGIN_PX, frame.shape[1])
    corner = Image.fromarray(frame[:height, :width])
    draw = ImageDraw.Draw(corner, "RGBA")
    draw.rectangle((MARGIN_PX + left - 3, MARGIN_PX + top - 3, MARGIN_PX + right + 3, MARGIN_PX + bottom + 3),
                   fill=PANEL)
    draw.text((MARGIN_PX, MARGIN_PX), text, fill=INK, font=font())
    frame[:height, :width] = np.asarray(corner)


def _scale_bar(draw: ImageDraw.ImageDraw, view: Projection) -> None:
    per_metre = view.metres_to_pixels()
    metres = nice_length(SCALE_BAR_FRACTION * view.width / per_metre)
    length = metres * per_metre
    x0, y = MARGIN_PX + 4, view.height - MARGIN_PX - 6
    label = f"{metres:g} m"
    size = font().getbbox(label)
    draw.rectangle((x0 - 4, y - size[3] - 10, x0 + max(length, size[2]) + 4, y + 4), fill=PANEL)
    draw.line((x0, y, x0 + length, y), fill=INK, width=3)
    for x in (x0, x0 + length):
        draw.line((x, y - 5, x, y), fill=INK, width=2)
    draw.text((x0, y - size[3] - 8), label, fill=INK, font=font())


def nice_length(limit: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above `limit` (> 0)."""
    power = 10.0 ** math.floor(math.log10(limit))
    return max(step * power for step in (1, 2, 5) if step * power <= limit * (1 + 1e-9))
