"""Side view of the braking quarter car, drawn by a small anti-aliased numpy rasteriser.

:class:`QuarterCarRenderer` draws, from the env's current model state, the chassis box, the
bush B, the trailing arm B-K-R, the coil spring P-S, the damper E-D, the wheel with a rotation
mark (β_W) on the road profile under it, gauges for the brake torque (against T_max) and the
braking slip (with λ* marked), and a line of text with speed, time, distance and μ.

Geometry is to scale (MODEL.md §1, positions relative to the chassis centre C, z up); the view
follows the car, the road moves under it. Only numpy is imported here; matplotlib is imported
on the first ``render("human")``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qcar_gym.envs import kernel as K
from qcar_gym.model import layout as L
from qcar_gym.model.kinematics import knuckle_point
from qcar_gym.model.road import road_profile

HEIGHT = 400
WIDTH = 600
#: Scene viewport: pixels per metre, the ground line (z = 0) and the width of the scene.
SCALE = 330.0
GROUND_ROW = 372.0
SCENE_WIDTH = 450
#: View centre relative to the chassis centre C [m].
VIEW_OFFSET_X = 0.05
# gauge panel: bar columns, top and bottom rows, width [px]
_TORQUE_COL = SCENE_WIDTH + 26.0
_SLIP_COL = SCENE_WIDTH + 94.0
_BAR_TOP = 60.0
_BAR_BOTTOM = 330.0
_BAR_WIDTH = 32.0

# colours (RGB)
SKY = (236, 241, 247)
PANEL = (250, 250, 250)
GROUND = (120, 104, 88)
CHASSIS = (70, 96, 140)
CHASSIS_EDGE = (40, 56, 86)
BRACKET = (55, 60, 70)
ARM = (210, 120, 40)
JOINT = (30, 30, 30)
SPRING = (200, 40, 40)
DAMPER = (60, 60, 60)
DAMPER_ROD = (150, 150, 150)
TIRE = (35, 35, 38)
RIM = (185, 188, 195)
MARK = (240, 200, 0)
TEXT = (20, 20, 20)
BAR_BG = (225, 225, 225)
TORQUE = (200, 60, 40)
SLIP_OK = (40, 150, 70)
SLIP_BAD = (210, 130, 20)
TARGET = (20, 60, 200)
TICK = (250, 250, 250)

#: 5x7 bitmap font: seven rows of five pixels per character ('#' = set).
_FONT_ROWS = {
    "0": ".###. #...# #..## #.#.# ##..# #...# .###.",
    "1": "..#.. .##.. ..#.. ..#.. ..#.. ..#.. .###.",
    "2": ".###. #...# ....# ...#. ..#.. .#... #####",
    "3": "##### ...#. ..#.. ...#. ....# #...# .###.",
    "4": "...#. ..##. .#.#. #..#. ##### ...#. ...#.",
    "5": "##### #.... ####. ....# ....# #...# .###.",
    "6": "..##. .#... #.... ####. #...# #...# .###.",
    "7": "##### ....# ...#. ..#.. .#... .#... .#...",
    "8": ".###. #...# #...# .###. #...# #...# .###.",
    "9": ".###. #...# #...# .#### ....# ...#. .##..",
    "A": ".###. #...# #...# ##### #...# #...# #...#",
    "B": "####. #...# #...# ####. #...# #...# ####.",
    "C": ".###. #...# #.... #.... #.... #...# .###.",
    "D": "###.. #..#. #...# #...# #...# #..#. ###..",
    "E": "##### #.... #.... ####. #.... #.... #####",
    "F": "##### #.... #.... ####. #.... #.... #....",
    "G": ".###. #...# #.... #.### #...# #...# .####",
    "H": "#...# #...# #...# ##### #...# #...# #...#",
    "I": ".###. ..#.. ..#.. ..#.. ..#.. ..#.. .###.",
    "J": "..### ...#. ...#. ...#. ...#. #..#. .##..",
    "K": "#...# #..#. #.#.. ##... #.#.. #..#. #...#",
    "L": "#.... #.... #.... #.... #.... #.... #####",
    "M": "#...# ##.## #.#.# #.#.# #...# #...# #...#",
    "N": "#...# #...# ##..# #.#.# #..## #...# #...#",
    "O": ".###. #...# #...# #...# #...# #...# .###.",
    "P": "####. #...# #...# ####. #.... #.... #....",
    "Q": ".###. #...# #...# #...# #.#.# #..#. .##.#",
    "R": "####. #...# #...# ####. #.#.. #..#. #...#",
    "S": ".#### #.... #.... .###. ....# ....# ####.",
    "T": "##### ..#.. ..#.. ..#.. ..#.. ..#.. ..#..",
    "U": "#...# #...# #...# #...# #...# #...# .###.",
    "V": "#...# #...# #...# #...# #...# .#.#. ..#..",
    "W": "#...# #...# #...# #.#.# #.#.# #.#.# .#.#.",
    "X": "#...# #...# .#.#. ..#.. .#.#. #...# #...#",
    "Y": "#...# #...# .#.#. ..#.. ..#.. ..#.. ..#..",
    "Z": "##### ....# ...#. ..#.. .#... #.... #####",
    ".": "..... ..... ..... ..... ..... .##.. .##..",
    ",": "..... ..... ..... ..... .##.. ..#.. .#...",
    "-": "..... ..... ..... ##### ..... ..... .....",
    "+": "..... ..#.. ..#.. ##### ..#.. ..#.. .....",
    "/": "..... ....# ...#. ..#.. .#... #.... .....",
    ":": "..... .##.. .##.. ..... .##.. .##.. .....",
    "=": "..... ..... ##### ..... ##### ..... .....",
    "%": "##... ##..# ...#. ..#.. .#... #..## ...##",
    "*": "..... ..#.. #.#.# .###. #.#.# ..#.. .....",
    "(": "...#. ..#.. .#... .#... .#... ..#.. ...#.",
    ")": ".#... ..#.. ...#. ...#. ...#. ..#.. .#...",
    "_": "..... ..... ..... ..... ..... ..... #####",
    " ": "..... ..... ..... ..... ..... ..... .....",
}


def _glyph(rows: str) -> np.ndarray:
    return np.array([[c == "#" for c in row] for row in rows.split()], dtype=np.float32)


_FONT = {char: _glyph(rows) for char, rows in _FONT_ROWS.items()}
_SCALED: dict[tuple[str, int], np.ndarray] = {}


def _scaled_glyph(char: str, scale: int) -> np.ndarray:
    key = (char, scale)
    if key not in _SCALED:
        glyph = _FONT.get(char, _FONT[" "])
        _SCALED[key] = np.kron(glyph, np.ones((scale, scale), dtype=np.float32))
    return _SCALED[key]


class Canvas:
    """An RGB float canvas with anti-aliased filled shapes (coverage from signed distances)."""

    def __init__(self, height: int, width: int):
        self.height = height
        self.width = width
        self.image = np.zeros((height, width, 3), dtype=np.float32)

    def clear(self, color) -> None:
        self.image[:] = color

    def fill_rect(self, x0: float, y0: float, x1: float, y1: float, color) -> None:
        """Axis-aligned rectangle [x0, x1] x [y0, y1] in pixels (edges anti-aliased)."""
        if x1 < x0:
            x0, x1 = x1, x0
        if y1 < y0:
            y0, y1 = y1, y0
        window = self._window(x0 - 1, y0 - 1, x1 + 1, y1 + 1)
        if window is None:
            return
        (r0, r1, c0, c1), px, py = window
        cover_x = np.clip(np.minimum(px + 0.5 - x0, x1 - (px - 0.5)), 0.0, 1.0)
        cover_y = np.clip(np.minimum(py + 0.5 - y0, y1 - (py - 0.5)), 0.0, 1.0)
        self._blend(r0, r1, c0, c1, cover_y * cover_x, color)

    def disc(self, cx: float, cy: float, radius: float, color) -> None:
        window = self._window(cx - radius - 1, cy - radius - 1, cx + radius + 1, cy + radius + 1)
        if window is None:
            return
        (r0, r1, c0, c1), px, py = window
        dist = np.hypot(px - cx, py - cy) - radius
        self._blend(r0, r1, c0, c1, np.clip(0.5 - dist, 0.0, 1.0), color)

    def ring(self, cx: float, cy: float, r_in: float, r_out: float, color) -> None:
        window = self._window(cx - r_out - 1, cy - r_out - 1, cx + r_out + 1, cy + r_out + 1)
        if window is None:
            return
        (r0, r1, c0, c1), px, py = window
        rho = np.hypot(px - cx, py - cy)
        dist = np.maximum(rho - r_out, r_in - rho)
        self._blend(r0, r1, c0, c1, np.clip(0.5 - dist, 0.0, 1.0), color)

    def line(self, x0: float, y0: float, x1: float, y1: float, width: float, color) -> None:
        """A segment of the given width with round caps."""
        half = 0.5 * width
        window = self._window(
            min(x0, x1) - half - 1, min(y0, y1) - half - 1, max(x0, x1) + half + 1,
            max(y0, y1) + half + 1,
        )  # fmt: skip
        if window is None:
            return
        (r0, r1, c0, c1), px, py = window
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        if length2 > 0.0:
            t = np.clip(((px - x0) * dx + (py - y0) * dy) / length2, 0.0, 1.0)
        else:
            t = np.zeros_like(px + py)
        dist = np.hypot(px - (x0 + t * dx), py - (y0 + t * dy)) - half
        self._blend(r0, r1, c0, c1, np.clip(0.5 - dist, 0.0, 1.0), color)

    def polyline(self, xs, ys, width: float, color) -> None:
        for i in range(len(xs) - 1):
            self.line(xs[i], ys[i], xs[i + 1], ys[i + 1], width, color)

    def fill_below(self, heights: np.ndarray, color, x_start: int = 0) -> None:
        """Fill every column x_start + j below the pixel row ``heights[j]`` (inf: nothing)."""
        finite = heights[np.isfinite(heights)]
        if finite.size == 0:
            return
        r0 = min(max(math.floor(finite.min()) - 1, 0), self.height)
        rows = np.arange(r0, self.height, dtype=np.float32)[:, None] + 0.5
        cover = np.clip(rows - heights[None, :].astype(np.float32) + 0.5, 0.0, 1.0)
        self._blend(r0, self.height, x_start, x_start + heights.shape[0], cover, color)

    def text(self, x: float, y: float, string: str, color, scale: int = 2) -> int:
        """Blit ``string`` (upper-cased, 5x7 font) with its top-left at (x, y); return its width."""
        cursor = round(float(x))
        top = round(float(y))
        for char in string.upper():
            glyph = _scaled_glyph(char, scale)
            r0, c0 = top, cursor
            r1, c1 = r0 + glyph.shape[0], c0 + glyph.shape[1]
            rr0, rr1 = max(r0, 0), min(r1, self.height)
            cc0, cc1 = max(c0, 0), min(c1, self.width)
            if rr0 < rr1 and cc0 < cc1:
                cover = glyph[rr0 - r0 : rr1 - r0, cc0 - c0 : cc1 - c0]
                self._blend(rr0, rr1, cc0, cc1, cover, color)
            cursor += 6 * scale
        return cursor - round(float(x))

    def to_uint8(self) -> np.ndarray:
        return np.clip(self.image + 0.5, 0.0, 255.0).astype(np.uint8)

    # -- internals -----------------------------------------------------------------------------
    def _window(self, x0: float, y0: float, x1: float, y1: float):
        c0 = max(math.floor(x0), 0)
        c1 = min(math.ceil(x1) + 1, self.width)
        r0 = max(math.floor(y0), 0)
        r1 = min(math.ceil(y1) + 1, self.height)
        if c0 >= c1 or r0 >= r1:
            return None
        px = np.arange(c0, c1, dtype=np.float32)[None, :] + 0.5
        py = np.arange(r0, r1, dtype=np.float32)[:, None] + 0.5
        return (r0, r1, c0, c1), px, py

    def _blend(self, r0: int, r1: int, c0: int, c1: int, cover: np.ndarray, color) -> None:
        cover = np.broadcast_to(cover, (r1 - r0, c1 - c0))[..., None]
        region = self.image[r0:r1, c0:c1]
        region += cover * (np.asarray(color, dtype=np.float32) - region)


def _surface_colour(mu: float):
    """Road surface colour: dark asphalt for μ_n ≈ 1, blue-white for ice."""
    t = min(max((mu - 0.1) / 0.9, 0.0), 1.0)
    ice = np.array((190.0, 215.0, 240.0))
    asphalt = np.array((50.0, 50.0, 55.0))
    return tuple(ice + t * (asphalt - ice))


class QuarterCarRenderer:
    """Renders a :class:`~qcar_gym.envs.quarter_car_brake.QuarterCarBrakeEnv` (see module doc).

    ``render("rgb_array")`` returns a ``(400, 600, 3)`` uint8 frame; ``render("human")`` shows
    it in a matplotlib window, or warns once and returns None where no display is available.
    """

    def __init__(self, env: Any):
        self.env = env
        self.canvas = Canvas(HEIGHT, WIDTH)
        self._figure = None
        self._image_artist = None
        self._warned_no_display = False
        self._static: np.ndarray | None = None

    # -- public API --------------------------------------------------------------------------
    def render(self, mode: str) -> np.ndarray | None:
        if mode == "rgb_array":
            return self.frame()
        if mode == "human":
            return self._show(self.frame())
        raise ValueError(f"render mode {mode!r}; allowed: ['rgb_array', 'human']")

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = None
        self._image_artist = None

    def __getstate__(self):  # a matplotlib window cannot be pickled or copied; drop it
        state = self.__dict__.copy()
        state["_figure"] = None
        state["_image_artist"] = None
        return state

    # -- drawing -------------------------------------------------------------------------------
    def frame(self) -> np.ndarray:
        """The current frame, ``(HEIGHT, WIDTH, 3)`` uint8."""
        env = self.env
        if env._arrays is None:
            raise RuntimeError("render() called before reset(); call env.reset() first")
        params = env._arrays.params
        road = env._arrays.road
        x = env.state
        car = env.car
        canvas = self.canvas
        if self._static is None:
            self._static = self._background()
        canvas.image[:] = self._static

        # world (u, z) [m] -> pixels; the view follows the chassis
        u_c = float(x[L.X_CHASSIS_X])
        z_c = float(params[L.P_CHASSIS_HEIGHT] + x[L.X_CHASSIS_Z])
        centre_col = 0.5 * SCENE_WIDTH
        view_u = u_c + VIEW_OFFSET_X

        def px(u: float) -> float:
            return centre_col + (u - view_u) * SCALE

        def py(z: float) -> float:
            return GROUND_ROW - z * SCALE

        def chassis_point(bx: float, bz: float):
            return px(u_c + bx), py(z_c + bz)

        def knuckle(bx: float, bz: float):
            kx, kz, _, _ = knuckle_point(params, x[: L.N_COORDINATES], bx, bz)
            return px(u_c + kx), py(z_c + kz)

        # chassis box with the brackets down to the bush and the spring/damper mounts
        box = (-0.52, 0.035, 0.62, 0.24)  # chassis box relative to C [m]
        x0, y0 = chassis_point(box[0], box[3])
        x1, y1 = chassis_point(box[2], box[1])
        canvas.fill_rect(x0 - 2, y0 - 2, x1 + 2, y1 + 2, CHASSIS_EDGE)
        canvas.fill_rect(x0, y0, x1, y1, CHASSIS)
        canvas.disc(*chassis_point(0.0, 0.0), 4.0, CHASSIS_EDGE)  # chassis centre C
        bush0 = chassis_point(params[L.P_CB_X], params[L.P_CB_Z])
        canvas.line(*chassis_point(params[L.P_CB_X] + 0.06, box[1]), *bush0, 9.0, BRACKET)
        canvas.line(*chassis_point(params[L.P_CB_X] - 0.06, box[1]), *bush0, 9.0, BRACKET)
        spring_top = chassis_point(params[L.P_CP_X], params[L.P_CP_Z])
        damper_top = chassis_point(params[L.P_CE_X], params[L.P_CE_Z])
        canvas.line(*chassis_point(params[L.P_CP_X], box[1]), *spring_top, 6.0, BRACKET)
        canvas.line(*chassis_point(params[L.P_CE_X], box[1]), *damper_top, 6.0, BRACKET)

        # wheel: tire, rim and a mark turning with β_W (forward rolling turns it clockwise)
        wx, wz = knuckle(params[L.P_BR_X], params[L.P_BR_Z])
        radius = params[L.P_TIRE_RADIUS] * SCALE
        canvas.disc(wx, wz, radius, TIRE)
        canvas.disc(wx, wz, 0.62 * radius, RIM)
        canvas.ring(wx, wz, 0.30 * radius, 0.36 * radius, (150, 153, 160))
        beta = float(x[L.X_WHEEL_ANGLE])
        for k in range(5):  # spokes
            angle = beta + k * 2.0 * math.pi / 5.0
            sx, sz = math.sin(angle), math.cos(angle)
            canvas.line(
                wx + 0.36 * radius * sx,
                wz - 0.36 * radius * sz,
                wx + 0.6 * radius * sx,
                wz - 0.6 * radius * sz,
                5.0,
                (150, 153, 160),
            )
        mx, mz = math.sin(beta), math.cos(beta)
        canvas.line(
            wx + 0.1 * radius * mx,
            wz - 0.1 * radius * mz,
            wx + 0.93 * radius * mx,
            wz - 0.93 * radius * mz,
            6.0,
            MARK,
        )

        # road profile under the car (drawn over the tire: the contact patch flattens it)
        cols = np.arange(SCENE_WIDTH, dtype=np.float64) + 0.5
        us = view_u + (cols - centre_col) / SCALE
        heights, _ = road_profile(road, us)
        ground_rows = GROUND_ROW - heights * SCALE
        canvas.fill_below(ground_rows, GROUND)
        mu_here = self._surface_mu(params, us)
        for mu_value in np.unique(mu_here):
            mask = mu_here == mu_value
            stripe = np.where(mask, ground_rows, np.inf)
            canvas.fill_below(stripe, _surface_colour(float(mu_value)))
            canvas.fill_below(np.where(mask, ground_rows + 7.0, np.inf), GROUND)
        for tick in np.arange(math.ceil(us[0] / 0.5) * 0.5, us[-1], 0.5):  # 0.5 m marks
            col = px(float(tick))
            row = GROUND_ROW - float(np.interp(tick, us, heights)) * SCALE
            canvas.line(col, row + 12.0, col, row + 24.0, 2.0, TICK)
        jump_x = float(params[L.P_MU_JUMP_X])
        if us[0] <= jump_x <= us[-1]:
            col = px(jump_x)
            canvas.line(col, GROUND_ROW - 60.0, col, GROUND_ROW + 10.0, 2.0, TARGET)
            canvas.text(col + 4.0, GROUND_ROW - 60.0, "MU JUMP", TARGET, scale=1)

        # suspension: trailing arm B-K-R, spring P-S, damper E-D, bush B
        bx, bz = px(u_c + params[L.P_CB_X] + x[L.X_BUSH_X]), py(z_c + params[L.P_CB_Z] + x[3])
        kx, kz = knuckle(params[L.P_BK_X], params[L.P_BK_Z])
        sx, sz = knuckle(params[L.P_BS_X], params[L.P_BS_Z])
        dx, dz = knuckle(params[L.P_BD_X], params[L.P_BD_Z])
        canvas.line(bx, bz, wx, wz, 14.0, ARM)
        canvas.line(bx, bz, kx, kz, 10.0, ARM)
        canvas.line(kx, kz, sx, sz, 10.0, ARM)
        canvas.line(kx, kz, dx, dz, 10.0, ARM)
        canvas.line(wx, wz, kx, kz, 10.0, ARM)
        self._spring(spring_top, (sx, sz))
        self._damper(damper_top, (dx, dz))
        canvas.ring(*bush0, 7.0, 11.0, JOINT)
        canvas.disc(bx, bz, 4.0, JOINT)
        for point in ((kx, kz), (sx, sz), (dx, dz), spring_top, damper_top):
            canvas.disc(*point, 3.5, JOINT)
        canvas.disc(wx, wz, 6.0, JOINT)

        self._panel(car)
        contact = float(u_c + knuckle_point(params, x, params[L.P_BR_X], params[L.P_BR_Z])[0])
        self._status(car, x, float(self._surface_mu(params, np.array([contact]))[0]))
        return canvas.to_uint8()

    @staticmethod
    def _surface_mu(params: np.ndarray, us: np.ndarray) -> np.ndarray:
        return np.where(us >= params[L.P_MU_JUMP_X], params[L.P_MU_AFTER_JUMP], params[L.P_MU])

    def _spring(self, top, bottom) -> None:
        (x0, y0), (x1, y1) = top, bottom
        length = math.hypot(x1 - x0, y1 - y0)
        if length < 1e-6:
            return
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        nx, ny = -uy, ux
        coils, amplitude, lead = 7, 9.0, 0.08
        s = np.concatenate(([0.0], np.linspace(lead, 1.0 - lead, 2 * coils + 1), [1.0]))
        zigzag = np.zeros(2 * coils + 1)
        zigzag[1:-1] = amplitude * np.where(np.arange(1, 2 * coils) % 2 == 0, 1.0, -1.0)
        offset = np.concatenate(([0.0], zigzag, [0.0]))
        xs = x0 + ux * s * length + nx * offset
        ys = y0 + uy * s * length + ny * offset
        self.canvas.polyline(xs, ys, 3.0, SPRING)

    def _damper(self, top, bottom) -> None:
        (x0, y0), (x1, y1) = top, bottom
        length = math.hypot(x1 - x0, y1 - y0)
        if length < 1e-6:
            return
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        body = min(0.55 * SCALE * 0.26, length)  # cylinder length, fixed to the lower mount
        self.canvas.line(x0, y0, x1, y1, 4.0, DAMPER_ROD)
        self.canvas.line(x1 - ux * body, y1 - uy * body, x1, y1, 11.0, DAMPER)

    def _background(self) -> np.ndarray:
        """The static part of the frame: sky, header, gauge panel with labels and scales."""
        canvas = Canvas(HEIGHT, WIDTH)
        canvas.clear(SKY)
        canvas.fill_rect(0, 0, SCENE_WIDTH, 60, (255, 255, 255))
        canvas.fill_rect(0, 60, SCENE_WIDTH, 61, (200, 200, 200))
        canvas.fill_rect(SCENE_WIDTH, 0, WIDTH, HEIGHT, PANEL)
        canvas.fill_rect(SCENE_WIDTH, 0, SCENE_WIDTH + 1, HEIGHT, (180, 180, 180))
        torque_max = float(self.env.config[K.K_TORQUE_MAX])
        for col, labels in ((_TORQUE_COL, ("BRAKE", "TORQUE")), (_SLIP_COL, ("", "SLIP"))):
            canvas.text(col - 6.0, 10.0, labels[0], TEXT, scale=1)
            canvas.text(col - 6.0, 22.0, labels[1], TEXT, scale=1)
            canvas.fill_rect(col, _BAR_TOP, col + _BAR_WIDTH, _BAR_BOTTOM, BAR_BG)
            for fraction in (0.0, 0.25, 0.5, 0.75, 1.0):
                row = _BAR_BOTTOM - (_BAR_BOTTOM - _BAR_TOP) * fraction
                canvas.line(col + _BAR_WIDTH, row, col + _BAR_WIDTH + 4.0, row, 1.0, TEXT)
        canvas.text(_TORQUE_COL - 6.0, 34.0, f"{torque_max:.0f}NM", TEXT, scale=1)
        canvas.text(_SLIP_COL - 6.0, 34.0, "0-1", TEXT, scale=1)
        canvas.text(_SLIP_COL - 6.0, _BAR_BOTTOM + 34.0, "*TARGET", TARGET, scale=1)
        return canvas.image.copy()

    def _panel(self, car: np.ndarray) -> None:
        """Gauges: brake torque |T_B| and the limit T_B^mx vs T_max; slip with λ* marked."""
        canvas = self.canvas
        torque_max = float(self.env.config[K.K_TORQUE_MAX])
        torque = abs(float(car[K.C_BRAKE_TORQUE]))
        limit = float(car[K.C_BRAKE_LIMIT])
        slip = float(car[K.C_SLIP])
        target = float(car[K.C_SLIP_TARGET])
        span = _BAR_BOTTOM - _BAR_TOP

        def level(fraction: float) -> float:
            return _BAR_BOTTOM - span * min(max(fraction, 0.0), 1.0)

        canvas.fill_rect(
            _TORQUE_COL, level(torque / torque_max), _TORQUE_COL + _BAR_WIDTH, _BAR_BOTTOM, TORQUE
        )
        row = level(limit / torque_max)  # T_B^mx after the actuator
        canvas.line(_TORQUE_COL - 5.0, row, _TORQUE_COL + _BAR_WIDTH + 5.0, row, 2.0, TEXT)
        canvas.text(_TORQUE_COL - 6.0, _BAR_BOTTOM + 10.0, f"{torque:4.0f}NM", TEXT, scale=1)
        canvas.text(_TORQUE_COL - 6.0, _BAR_BOTTOM + 22.0, f"MX{limit:4.0f}", TEXT, scale=1)

        ok = abs(slip - target) <= max(0.05, 0.5 * target)
        colour = SLIP_OK if ok else SLIP_BAD
        canvas.fill_rect(_SLIP_COL, level(slip), _SLIP_COL + _BAR_WIDTH, _BAR_BOTTOM, colour)
        row = level(target)
        canvas.line(_SLIP_COL - 6.0, row, _SLIP_COL + _BAR_WIDTH + 6.0, row, 3.0, TARGET)
        canvas.text(_SLIP_COL + _BAR_WIDTH + 8.0, row - 3.0, "*", TARGET, scale=1)
        canvas.text(_SLIP_COL - 2.0, _BAR_BOTTOM + 10.0, f"{slip:5.3f}", TEXT, scale=1)
        canvas.text(_SLIP_COL - 2.0, _BAR_BOTTOM + 22.0, f"*{target:5.3f}", TARGET, scale=1)

    def _status(self, car: np.ndarray, x: np.ndarray, mu: float) -> None:
        speed = float(x[L.X_VEHICLE_SPEED]) * 3.6
        time = float(car[K.C_TIME])
        distance = float(x[L.X_CHASSIS_X])
        self.canvas.text(8, 8, f"V{speed:6.1f} KM/H   T{time:6.2f} S", TEXT, scale=2)
        self.canvas.text(8, 34, f"X{distance:7.2f} M    MU{mu:5.2f}", TEXT, scale=2)

    # -- human mode ----------------------------------------------------------------------------
    def _show(self, frame: np.ndarray) -> None:
        import matplotlib

        if not self._has_display(matplotlib):
            if not self._warned_no_display:
                self._warned_no_display = True
                from gymnasium import logger

                logger.warn(
                    "render_mode='human' needs a display and an interactive matplotlib backend "
                    f"(backend is {matplotlib.get_backend()!r}); not showing anything. "
                    "Use render_mode='rgb_array' to get the frames."
                )
            return None
        import matplotlib.pyplot as plt

        if self._figure is None or not plt.fignum_exists(self._figure.number):
            plt.ion()
            self._figure = plt.figure("QuarterCarBrake-v0", figsize=(WIDTH / 100, HEIGHT / 100))
            axes = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._image_artist = axes.imshow(frame, interpolation="nearest")
            plt.show(block=False)
        else:
            self._image_artist.set_data(frame)
        fps = self.env.metadata.get("render_fps", 50)
        plt.pause(1.0 / fps)
        return None

    @staticmethod
    def _has_display(matplotlib) -> bool:
        import os
        import sys

        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            return False
        import matplotlib.pyplot as plt

        backend = plt.get_backend().lower()
        try:
            from matplotlib.backends import BackendFilter, backend_registry

            interactive = {
                b.lower() for b in backend_registry.list_builtin(BackendFilter.INTERACTIVE)
            }
        except ImportError:  # matplotlib < 3.9
            from matplotlib import rcsetup

            interactive = {b.lower() for b in rcsetup.interactive_bk}
        return backend in interactive
