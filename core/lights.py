"""Area lights as polygons (DESIGN.md, Units).

A light is a planar polygon that emits a constant radiance ``radiance * color`` from one
side only: the side from which its corners are seen counter-clockwise. Blender's SQUARE and
RECTANGLE lights are such polygons exactly; DISK and ELLIPSE lights become regular polygons of
the same area.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import UnsupportedLight
from .polygons import newell


@dataclass
class AreaLight:
    """A one-sided Lambertian polygon emitter.

    corners: (K,3) world space, counter-clockwise seen from the lit side.
    radiance: W m^-2 sr^-1 (scalar), multiplied by ``color`` (3,) for the RGB bake.
    """

    corners: np.ndarray
    radiance: float = 1.0
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    name: str = ""

    def __post_init__(self):
        self.corners = np.asarray(self.corners, dtype=np.float64).reshape(-1, 3)
        self.color = np.asarray(self.color, dtype=np.float64).reshape(3)
        self.radiance = float(self.radiance)
        if len(self.corners) < 3 or not np.all(np.isfinite(self.corners)):
            raise UnsupportedLight(f"Light '{self.name}': needs at least 3 finite corners")
        nn = newell(self.corners)
        area2 = float(np.linalg.norm(nn))
        if area2 <= 1e-300:
            raise UnsupportedLight(f"Light '{self.name}': zero area")
        self.normal = nn / area2  # unit, pointing to the lit side
        self.area = 0.5 * area2
        self.center = self.corners.mean(axis=0)

    @classmethod
    def from_power(cls, corners, watts: float, color=(1.0, 1.0, 1.0), name: str = "") -> "AreaLight":
        """Blender's convention with ``normalize`` on: L = watts / (pi * area)."""
        light = cls(corners, 1.0, color, name)
        light.radiance = float(watts) / (math.pi * light.area)
        return light


def regular_polygon_equal_area(rx: float, ry: float, segments: int) -> np.ndarray:
    """(segments,2) counter-clockwise regular polygon with the area of the ellipse (rx, ry)."""
    n = int(segments)
    if n < 3:
        raise UnsupportedLight("disk and ellipse lights need at least 3 segments")
    # area of a regular n-gon of circumradius R is n/2 R^2 sin(2 pi / n); match pi r^2
    k = math.sqrt(2.0 * math.pi / (n * math.sin(2.0 * math.pi / n)))
    t = 2.0 * math.pi * np.arange(n) / n
    return np.stack([rx * k * np.cos(t), ry * k * np.sin(t)], axis=1)


def light_from_blender(matrix_world, shape: str, size: float, size_y: float, power: float,
                       color=(1.0, 1.0, 1.0), spread: float = math.pi, normalize: bool = True,
                       segments: int = 32, name: str = "") -> AreaLight:
    """The polygon of a Blender area light, in world space, with Cycles' radiance.

    matrix_world: (4,4) object matrix (scale included: the area is measured in world space).
    spread: radians as bpy reports it; below pi the emission is not Lambertian.
    """
    if spread < math.pi - 1e-6:
        raise UnsupportedLight(
            f"Light '{name}': spread {math.degrees(spread):.1f}° is below 180°; "
            "its emission is not Lambertian, so it cannot be baked exactly (skipped)")
    if shape == "SQUARE":
        hx = hy = 0.5 * size
        local2 = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    elif shape == "RECTANGLE":
        hx, hy = 0.5 * size, 0.5 * size_y
        local2 = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    elif shape == "DISK":
        local2 = regular_polygon_equal_area(0.5 * size, 0.5 * size, segments)
    elif shape == "ELLIPSE":
        local2 = regular_polygon_equal_area(0.5 * size, 0.5 * size_y, segments)
    else:
        raise UnsupportedLight(f"Light '{name}': unknown area light shape {shape!r}")
    if size <= 0 or (shape in ("RECTANGLE", "ELLIPSE") and size_y <= 0):
        raise UnsupportedLight(f"Light '{name}': zero size")
    M = np.asarray(matrix_world, dtype=np.float64).reshape(4, 4)
    local = np.concatenate([local2, np.zeros((len(local2), 1)), np.ones((len(local2), 1))], axis=1)
    corners = (local @ M.T)[:, :3]
    # Lit side is local -Z. The polygon is CCW seen from +Z; reverse it so that it is CCW seen
    # from the lit side, then check against the transformed axis (a mirroring matrix flips it).
    corners = corners[::-1].copy()
    lit_dir = -M[:3, 2]
    if np.dot(newell(corners), lit_dir) < 0:
        corners = corners[::-1].copy()
    light = AreaLight(corners, 1.0, color, name)
    if not np.isfinite(light.area) or light.area <= 0:
        raise UnsupportedLight(f"Light '{name}': zero area after its transform")
    light.radiance = float(power) / (math.pi * light.area) if normalize else float(power) / math.pi
    return light
