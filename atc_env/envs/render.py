"""Top-down pictures of the arrivals world (the paper's Fig. 6), drawn with pygame offscreen.

A square map in km around the airport: runways, range rings with their distances, every
aircraft as a heading triangle with its trail and a label (callsign, altitude in hundreds of
feet above the airport), agents in orange and replayed traffic in blue, each agent's goal (its
recorded final state) as a diamond joined to the agent, planned paths (`Scene.paths`, set with
`ArrivalsParallelEnv.set_planned_path`) as violet lines, a circle of the separation radius
around each aircraft (red when separation is lost), the routing cost as a shaded background
with its scale when one is supplied, a legend and the clock.

The renderer knows nothing of the env: `Renderer(**env.static_scene())` takes what stays fixed
(runways, the routing cost, sizes) and `render(env.scene(), mode)` draws a `Scene`. The static
layer (background, routing shade, rings, runways, legend) is drawn once and blitted each frame,
so a 600x600 frame takes a few milliseconds.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless: draw offscreen
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from atc_env.routing_map import column_cheapest  # noqa: E402
from atc_env.units import FT  # noqa: E402

BACKGROUND = (18, 24, 33)
GRID_LINE = (42, 52, 66)
RING_LABEL = (140, 155, 175)  # range ring distances: readable on the background
RUNWAY = (235, 235, 235)
AGENT = (255, 150, 40)
REPLAY = (90, 170, 255)
GOAL = (255, 215, 90)
LOSS = (235, 60, 60)
TEXT = (220, 225, 230)
CORRIDOR = (40, 120, 80)  # tint of cheap routing cells
PLAN = (190, 110, 255)  # planned paths
PLAN_WIDTH = 2  # px


@dataclass(frozen=True)
class Scene:
    """One frame's content, built by the env (`ArrivalsParallelEnv.scene`)."""

    time: float | None  # UNIX s, shown as the clock
    names: tuple[str, ...]  # every aircraft airborne
    callsigns: tuple[str, ...]
    states: np.ndarray  # (M, 4) x, y, z, phi
    is_agent: np.ndarray  # (M,) bool
    losses: np.ndarray  # (M,) bool: within the separation minima of another aircraft
    trails: tuple[np.ndarray, ...]  # (k, >=2) past positions of each aircraft
    goals: np.ndarray = field(
        default_factory=lambda: np.zeros((0, 4))
    )  # (G, 4) goals of the live agents
    goal_owners: tuple[str, ...] = ()  # (G,) the agent of each goal
    paths: tuple[np.ndarray, ...] = ()  # (N, 2) x, y m: planned paths from now on


class Renderer:
    """Draws frames of a map centred on the airport; `radius` metres from centre to edge."""

    def __init__(
        self,
        runways: list[tuple[tuple[float, float], tuple[float, float]]] = (),
        size: int = 600,
        radius: float = 80_000.0,
        routing=None,
        separation_radius: float | None = None,
        airspace_radius: float | None = None,
        title: str = "",
    ) -> None:
        if size < 64 or radius <= 0:
            raise ValueError(
                f"render size must be >= 64 px and radius positive, got {size}, {radius}"
            )
        pygame.font.init()
        self.size = int(size)
        self.radius = float(radius)
        self.scale = self.size / (2.0 * self.radius)  # px per metre
        self.separation_radius = separation_radius
        self.airspace_radius = airspace_radius
        self.title = title
        self.font = pygame.font.Font(None, max(12, self.size // 45))
        self._labels: dict[str, pygame.Surface] = {}  # rendered text is the slow part: reuse it
        self._window = None
        self.static = self._static_layer(runways, routing)
        self.canvas = pygame.Surface((self.size, self.size))

    # -- geometry ----------------------------------------------------------------------

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World metres to pixel coordinates (y up on the map).  (..., 2) -> (..., 2)"""
        xy = np.asarray(xy, dtype=np.float64)
        px = np.empty_like(xy)
        px[..., 0] = self.size / 2 + xy[..., 0] * self.scale
        px[..., 1] = self.size / 2 - xy[..., 1] * self.scale
        return px

    def _static_layer(self, runways, routing) -> pygame.Surface:
        surface = pygame.Surface((self.size, self.size))
        surface.fill(BACKGROUND)
        if routing is not None:
            shade = routing_shade(routing, self.size, self.radius)
            surface.blit(
                pygame.surfarray.make_surface(np.ascontiguousarray(shade.transpose(1, 0, 2))),
                (0, 0),
            )
        centre = self.size // 2
        # Ring labels stop above the bottom band (counts line, and the cost scale when shown).
        bottom = self.size - (
            4 * self.font.get_height() + max(8, self.size // 60)
            if routing is not None
            else 2 * self.font.get_height()
        )
        step = 20_000.0 if self.radius > 30_000 else 5_000.0
        for r in np.arange(
            step, self.radius * 1.5, step
        ):  # range rings, labelled on the 45 degree diagonal
            pygame.draw.circle(surface, GRID_LINE, (centre, centre), int(r * self.scale), 1)
            label = self.font.render(f"{r / 1000:.0f} km", True, RING_LABEL)
            at = centre + int(r * self.scale / np.sqrt(2.0))
            if at + label.get_width() < self.size and at + label.get_height() < bottom:
                surface.blit(label, (at + 2, at + 2))
        if routing is not None:
            self._cost_scale(surface, routing.unseen)
        if self.airspace_radius and self.airspace_radius * self.scale < self.size:
            pygame.draw.circle(
                surface,
                _dim(LOSS, 0.6),
                (centre, centre),
                int(self.airspace_radius * self.scale),
                1,
            )
        for a, b in runways:
            pa, pb = self.to_px(np.array([a, b]))
            pygame.draw.line(surface, RUNWAY, pa, pb, max(2, self.size // 200))
        self._legend(surface)
        return surface

    def _legend(self, surface: pygame.Surface) -> None:
        """Top right: what the colours and marks mean."""
        line = self.font.get_height() + 2
        entries = [
            ("agent", AGENT, "triangle"),
            ("replayed", REPLAY, "triangle"),
            ("agent's goal", GOAL, "diamond"),
            ("planned path", PLAN, "line"),
            ("loss of separation", LOSS, "triangle"),
        ]
        if self.separation_radius:
            entries.append(
                (f"separation radius {self.separation_radius / 1000:.1f} km", _dim(AGENT), "circle")
            )
        if self.airspace_radius and self.airspace_radius * self.scale < self.size:
            entries.append(("airspace edge", _dim(LOSS, 0.6), "circle"))
        width = max(self.font.size(text)[0] for text, _, _ in entries) + line + 12
        x0, y0 = self.size - width - 6, 6
        box = pygame.Surface((width, line * len(entries) + 8))
        box.set_alpha(200)
        box.fill(BACKGROUND)
        surface.blit(box, (x0, y0))
        for n, (text, colour, mark) in enumerate(entries):
            cx, cy = x0 + 4 + line // 2, y0 + 4 + n * line + line // 2
            r = max(3, line // 3)
            if mark == "triangle":
                pygame.draw.polygon(
                    surface, colour, ((cx + r, cy), (cx - r, cy - r), (cx - r, cy + r))
                )
            elif mark == "diamond":
                pygame.draw.polygon(
                    surface, colour, ((cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)), 1
                )
            elif mark == "line":
                pygame.draw.line(surface, colour, (cx - r, cy), (cx + r, cy), PLAN_WIDTH)
            else:
                pygame.draw.circle(surface, colour, (cx, cy), r, 1)
            surface.blit(
                self.font.render(text, True, TEXT),
                (x0 + 8 + line, cy - self.font.get_height() // 2),
            )

    def _cost_scale(self, surface: pygame.Surface, default: float) -> None:
        """Bottom right: the shading's scale, cheapest routing weight 0 .. the default of unseen
        cells."""
        width, height = self.size // 4, max(8, self.size // 60)
        x0, y0 = self.size - width - 10, self.size - 3 * self.font.get_height() - height
        bg, tint = np.array(BACKGROUND, float), np.array(CORRIDOR, float)
        for i in range(width):
            cheap = 1.0 - i / max(width - 1, 1)
            colour = tuple(int(v) for v in bg + cheap * (tint - bg))
            pygame.draw.line(surface, colour, (x0 + i, y0), (x0 + i, y0 + height))
        pygame.draw.rect(surface, GRID_LINE, (x0, y0, width, height), 1)
        caption = self.font.render("routing cost J_a (cheapest over altitude, heading)", True, TEXT)
        surface.blit(
            caption, (min(x0, self.size - caption.get_width() - 4), y0 - self.font.get_height() - 2)
        )
        for text, x in (("0", x0), (f"{default:.0f} (unseen)", x0 + width)):
            label = self.font.render(text, True, TEXT)
            surface.blit(label, (min(x, self.size - label.get_width() - 4), y0 + height + 2))

    # -- frames ------------------------------------------------------------------------

    def draw(self, scene: Scene) -> pygame.Surface:
        """Draw one frame of a Scene onto the canvas."""
        c = self.canvas
        c.blit(self.static, (0, 0))
        states, is_agent, losses = scene.states, scene.is_agent, scene.losses
        for trail, agent in zip(scene.trails, is_agent):
            if len(trail) > 1:
                pygame.draw.lines(
                    c,
                    _dim(AGENT if agent else REPLAY),
                    False,
                    self.to_px(np.asarray(trail)[:, :2]),
                    1,
                )
        px = self.to_px(states[:, :2]) if len(scene.names) else np.zeros((0, 2))
        where = {name: px[m] for m, name in enumerate(scene.names)}
        tri = max(4.0, self.size / 90)
        for goal, owner in zip(scene.goals, scene.goal_owners):
            gx, gy = self.to_px(goal[:2])
            if owner in where:
                pygame.draw.line(c, _dim(GOAL, 0.3), where[owner], (gx, gy), 1)
            r = tri * 0.8
            pygame.draw.polygon(
                c, GOAL, ((gx, gy - r), (gx + r, gy), (gx, gy + r), (gx - r, gy)), 1
            )
        for path in scene.paths:  # over the goal lines, under the aircraft
            if len(path) > 1:
                pygame.draw.lines(c, PLAN, False, self.to_px(np.asarray(path)[:, :2]), PLAN_WIDTH)
        for m in range(len(scene.names)):
            colour = AGENT if is_agent[m] else REPLAY
            x, y = px[m]
            if self.separation_radius:
                r = int(self.separation_radius * self.scale)
                if r >= 2:
                    pygame.draw.circle(
                        c, LOSS if losses[m] else _dim(colour), (int(x), int(y)), r, 1
                    )
            phi = states[m, 3]
            # Screen y points down: a bearing phi is (cos phi, -sin phi) on screen.
            nose = (x + tri * np.cos(phi), y - tri * np.sin(phi))
            left = (x + tri * 0.6 * np.cos(phi + 2.5), y - tri * 0.6 * np.sin(phi + 2.5))
            right = (x + tri * 0.6 * np.cos(phi - 2.5), y - tri * 0.6 * np.sin(phi - 2.5))
            pygame.draw.polygon(c, LOSS if losses[m] else colour, (nose, left, right))
            label = f"{scene.callsigns[m]} {max(0.0, states[m, 2] / FT / 100):03.0f}"
            c.blit(self._label(label, colour), (x + tri + 2, y - tri))
        if scene.time is not None:
            clock = datetime.fromtimestamp(scene.time, tz=timezone.utc).strftime(
                "%Y-%m-%d %H:%M:%S UTC"
            )
            c.blit(self.font.render(f"{self.title}  {clock}", True, TEXT), (8, 8))
        n_agents = int(np.sum(is_agent))
        counts = (
            f"agents {n_agents}  replayed {len(scene.names) - n_agents}  "
            f"losses {int(np.sum(losses))}"
        )
        c.blit(self.font.render(counts, True, TEXT), (8, self.size - 8 - self.font.get_height()))
        return c

    def render(self, scene: Scene, mode: str):
        """Draw a Scene; a fresh (H, W, 3) uint8 array for "rgb_array", None for "human"."""
        surface = self.draw(scene)
        if mode == "human":
            if self._window is None:
                pygame.display.init()
                self._window = pygame.display.set_mode((self.size, self.size))
                pygame.display.set_caption("atc_env arrivals")
            self._window.blit(surface, (0, 0))
            pygame.event.pump()
            pygame.display.flip()
            return None
        return frame_array(surface)

    def _label(self, text: str, colour) -> pygame.Surface:
        key = f"{text}|{colour}"
        surf = self._labels.get(key)
        if surf is None:
            if len(self._labels) > 4096:
                self._labels.clear()
            surf = self._labels[key] = self.font.render(text, True, colour)
        return surf

    def close(self) -> None:
        if self._window is not None:
            pygame.display.quit()
            self._window = None


def frame_array(surface: pygame.Surface) -> np.ndarray:
    """A fresh contiguous (H, W, 3) uint8 copy of a surface (pygame stores it as (W, H))."""
    return np.ascontiguousarray(pygame.surfarray.array3d(surface).transpose(1, 0, 2))


def routing_shade(routing, size: int, radius: float) -> np.ndarray:
    """(size, size, 3) uint8 background: the cheapest routing weight over altitude and heading
    per horizontal cell, summed over the grid's levels, cheap cells tinted (a cell unseen at
    every level costs `routing.unseen`)."""
    res_x, res_y = routing.grid.resolution[0], routing.grid.resolution[1]
    # Pixel centres in world metres, then their base routing cells.
    coords = (np.arange(size) + 0.5) / size * 2 * radius - radius
    ix = np.floor(coords / res_x).astype(np.int64)  # by pixel column
    iy = np.floor(-coords / res_y).astype(np.int64)  # by pixel row (y up)
    value = column_cheapest(routing, ix, iy)  # (rows, cols)
    cheap = 1.0 - np.clip(value / max(routing.unseen, 1e-9), 0.0, 1.0)  # 1 = free corridor
    bg, tint = np.array(BACKGROUND, float), np.array(CORRIDOR, float)
    return (bg + cheap[..., None] * (tint - bg)).astype(np.uint8)


def _dim(colour: tuple[int, int, int], factor: float = 0.45) -> tuple[int, int, int]:
    return tuple(int(v * factor + b * (1 - factor)) for v, b in zip(colour, BACKGROUND))
