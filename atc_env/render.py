"""Top-down pictures of the arrivals world (the paper's Fig. 6), drawn with pygame offscreen.

A square map in km around the airport: runways, every aircraft as a heading triangle with its
trail and a label (callsign, altitude in hundreds of feet above the airport), agents in orange
and replayed traffic in blue, a circle of the separation radius around each aircraft (red when
separation is lost), the routing cost as a shaded background when one is supplied, and the
clock. The static layer (background, routing shade, grid, runways) is drawn once to a surface
and blitted each frame, so a 600x600 frame takes a few milliseconds.
"""

from __future__ import annotations

import os
from datetime import datetime, timezone

import numpy as np

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless: draw offscreen
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from atc_env.grid import EMPTY_KEY, unpack_keys  # noqa: E402

BACKGROUND = (18, 24, 33)
GRID_LINE = (42, 52, 66)
RUNWAY = (235, 235, 235)
AGENT = (255, 150, 40)
REPLAY = (90, 170, 255)
LOSS = (235, 60, 60)
TEXT = (220, 225, 230)
CORRIDOR = (40, 120, 80)  # tint of cheap routing cells

FT = 0.3048


class Renderer:
    """Draws frames of a map centred on the airport; `radius` metres from centre to edge."""

    def __init__(
        self,
        runways: list[tuple[tuple[float, float], tuple[float, float]]] = (),
        size: int = 600,
        radius: float = 80_000.0,
        routing=None,
        separation_radius: float | None = None,
        title: str = "",
    ) -> None:
        if size < 64 or radius <= 0:
            raise ValueError(f"render size must be >= 64 px and radius positive, got {size}, {radius}")
        pygame.font.init()
        self.size = int(size)
        self.radius = float(radius)
        self.scale = self.size / (2.0 * self.radius)  # px per metre
        self.separation_radius = separation_radius
        self.title = title
        self.font = pygame.font.Font(None, max(12, self.size // 45))
        self._labels: dict[str, pygame.Surface] = {}  # rendered text is the slow part: reuse it
        self._window = None
        self.static = self._static_layer(runways, routing)
        self.canvas = pygame.Surface((self.size, self.size))

    @classmethod
    def for_env(cls, env) -> "Renderer":
        """A renderer for an ArrivalsParallelEnv: its airport's runways, cost and view."""
        from atc_env.arrivals import cached_airport

        cfg = env.config
        airport = cached_airport(cfg.airport)
        runways = [
            ((r.x, r.y), (r.x + r.length_m * np.cos(r.phi), r.y + r.length_m * np.sin(r.phi))) for r in airport.runways
        ]
        cost = cfg.cost
        routing = getattr(cost, "routing", None)
        separation = getattr(cost, "separation", None)
        sep_radius = separation.v_xy if separation is not None else cfg.separation_xy
        return cls(runways, cfg.render_size, cfg.render_radius, routing, sep_radius, title=airport.icao)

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
            surface.blit(pygame.surfarray.make_surface(np.ascontiguousarray(shade.transpose(1, 0, 2))), (0, 0))
        step = 20_000.0 if self.radius > 30_000 else 5_000.0
        for r in np.arange(step, self.radius * 1.5, step):  # range rings every 20 km
            pygame.draw.circle(surface, GRID_LINE, (self.size // 2, self.size // 2), int(r * self.scale), 1)
            label = self.font.render(f"{r / 1000:.0f} km", True, GRID_LINE)
            surface.blit(label, (self.size // 2 + int(r * self.scale) + 2, self.size // 2 + 2))
        for a, b in runways:
            pa, pb = self.to_px(np.array([a, b]))
            pygame.draw.line(surface, RUNWAY, pa, pb, max(2, self.size // 200))
        return surface

    # -- frames ------------------------------------------------------------------------

    def draw(
        self,
        names: list[str],
        states: np.ndarray,
        is_agent: np.ndarray,
        trails: dict[str, list[np.ndarray]],
        labels: list[str],
        losses: np.ndarray,
        time: float | None,
    ) -> pygame.Surface:
        """Draw one frame onto the canvas.  states (M, 4), is_agent (M,), losses (M,) bool"""
        c = self.canvas
        c.blit(self.static, (0, 0))
        for name, agent in zip(names, is_agent):
            trail = trails.get(name)
            if trail and len(trail) > 1:
                pts = self.to_px(np.asarray(trail)[:, :2])
                pygame.draw.lines(c, _dim(AGENT if agent else REPLAY), False, pts, 1)
        px = self.to_px(states[:, :2]) if len(names) else np.zeros((0, 2))
        tri = max(4.0, self.size / 90)
        for m, name in enumerate(names):
            colour = AGENT if is_agent[m] else REPLAY
            x, y = px[m]
            if self.separation_radius:
                r = int(self.separation_radius * self.scale)
                if r >= 2:
                    pygame.draw.circle(c, LOSS if losses[m] else _dim(colour), (int(x), int(y)), r, 1)
            phi = states[m, 3]
            # Screen y points down: a bearing phi is (cos phi, -sin phi) on screen.
            nose = (x + tri * np.cos(phi), y - tri * np.sin(phi))
            left = (x + tri * 0.6 * np.cos(phi + 2.5), y - tri * 0.6 * np.sin(phi + 2.5))
            right = (x + tri * 0.6 * np.cos(phi - 2.5), y - tri * 0.6 * np.sin(phi - 2.5))
            pygame.draw.polygon(c, LOSS if losses[m] else colour, (nose, left, right))
            c.blit(self._label(labels[m], colour), (x + tri + 2, y - tri))
        if time is not None:
            clock = datetime.fromtimestamp(time, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
            c.blit(self.font.render(f"{self.title}  {clock}", True, TEXT), (8, 8))
        legend = f"agents {int(np.sum(is_agent))}  replayed {len(names) - int(np.sum(is_agent))}  losses {int(np.sum(losses))}"
        c.blit(self.font.render(legend, True, TEXT), (8, self.size - 8 - self.font.get_height()))
        return c

    def render(self, env, mode: str):
        """Draw the env now; a fresh (H, W, 3) uint8 array for "rgb_array", None for "human"."""
        names, states, is_agent = env.airborne()
        labels, losses = [], np.zeros(len(names), dtype=bool)
        if len(names) > 1:
            dxy = np.hypot(states[:, None, 0] - states[None, :, 0], states[:, None, 1] - states[None, :, 1])
            dz = np.abs(states[:, None, 2] - states[None, :, 2])
            close = (dxy < env.config.separation_xy) & (dz < env.config.separation_z)
            np.fill_diagonal(close, False)
            losses = close.any(axis=1)
        for name, s in zip(names, states):
            labels.append(f"{env.flight(name).callsign} {max(0.0, s[2] / FT / 100):03.0f}")
        surface = self.draw(names, states, is_agent, env._trails, labels, losses, env.time)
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
    per horizontal cell, cheap cells tinted (unseen cells cost `routing.default`)."""
    keys = np.asarray(routing.table_keys)
    rows = np.asarray(routing.table_rows)
    used = keys != EMPTY_KEY
    cells = unpack_keys(keys[used])  # (N, 4)
    weights = np.maximum(np.asarray(routing.weights, dtype=np.float64)[rows[used]], 0.0)
    res_x, res_y = routing.grid.resolution[0], routing.grid.resolution[1]
    # Pixel centres in world metres, then their routing cells.
    coords = (np.arange(size) + 0.5) / size * 2 * radius - radius
    ix = np.floor(coords / res_x).astype(np.int64)  # by pixel column
    iy = np.floor(-coords / res_y).astype(np.int64)  # by pixel row (y up)
    lo_x, lo_y = ix.min(), iy.min()
    best = np.full((ix.max() - lo_x + 1, iy.max() - lo_y + 1), float(routing.default))
    inside = (cells[:, 0] >= lo_x) & (cells[:, 0] <= ix.max()) & (cells[:, 1] >= lo_y) & (cells[:, 1] <= iy.max())
    np.minimum.at(best, (cells[inside, 0] - lo_x, cells[inside, 1] - lo_y), weights[inside])
    value = best[ix[None, :] - lo_x, iy[:, None] - lo_y]  # (rows, cols)
    cheap = 1.0 - np.clip(value / max(float(routing.default), 1e-9), 0.0, 1.0)  # 1 = free corridor
    bg, tint = np.array(BACKGROUND, float), np.array(CORRIDOR, float)
    return (bg + cheap[..., None] * (tint - bg)).astype(np.uint8)


def _dim(colour: tuple[int, int, int], factor: float = 0.45) -> tuple[int, int, int]:
    return tuple(int(v * factor + b * (1 - factor)) for v, b in zip(colour, BACKGROUND))
