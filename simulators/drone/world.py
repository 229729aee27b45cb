"""The fixed geometry of the drone task (paper §V-A): tunnel, drone, camera, obstacle ranges.

Everything that is *not* drawn per environment lives in one frozen ``DroneWorld``; both
backends and the environment sampler read it, so they cannot disagree about a constant.

Frame: x to the right (walls at x = ±``tunnel_half_width``), y along the tunnel (the drone
starts at y = 0 and flies towards +y), z up (floor at z = 0, ceiling at z = ``tunnel_height``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pac_certify.errors import InvalidInputError

__all__ = ["DroneWorld"]


@dataclass(frozen=True)
class DroneWorld:
    """Constants of the drone task. Defaults follow the paper and the original code (issue 6)."""

    #: walls at x = ±5 m
    tunnel_half_width: float = 5.0
    #: floor at z = 0, ceiling at z = 4 m (the drone starts half-way up)
    tunnel_height: float = 4.0
    #: start position of the drone, facing +y
    start: tuple[float, float, float] = (0.0, 0.0, 2.0)
    #: the drone is a sphere of this radius (m) for collisions
    drone_radius: float = 0.2
    #: obstacle radii ~ U[0.05, 0.30] m
    radius_range: tuple[float, float] = (0.05, 0.30)
    #: obstacle centres (x, y) ~ U[-5, 5] x U[0, 14] m, at mid-height of the tunnel
    field_x: tuple[float, float] = (-5.0, 5.0)
    field_y: tuple[float, float] = (0.0, 14.0)
    #: rejection sampling: no obstacle surface within this distance of the start (original code)
    start_clearance: float = 1.25
    #: obstacles are *seen* as regular prisms with this many faces circumscribing the cylinder
    n_facets: int = 16
    #: depth image side (pixels) and field of view (degrees, horizontal = vertical)
    image_size: int = 50
    fov_deg: float = 130.0
    #: depth is clipped to this far distance (m)
    max_depth: float = 20.0
    #: K, the number of primitives per episode
    horizon: int = 12
    #: checked waypoints per primitive
    n_waypoints: int = 20
    #: the drone advances speed * duration in y per primitive (1.25 m)
    speed: float = 1.25
    duration: float = 1.0
    #: lateral profile sigmoid(gain * (t - T/2)), normalised to go exactly from 0 to 1
    sigmoid_gain: float = 6.5
    #: end-point offsets dx, dz (m); the library is their Cartesian product (25 primitives)
    offsets: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)

    def __post_init__(self) -> None:
        positive = {
            "tunnel_half_width": self.tunnel_half_width,
            "tunnel_height": self.tunnel_height,
            "drone_radius": self.drone_radius,
            "max_depth": self.max_depth,
            "speed": self.speed,
            "duration": self.duration,
            "sigmoid_gain": self.sigmoid_gain,
        }
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidInputError(f"{name} must be a positive number, got {value!r}")
        for name, value, low in (
            ("horizon", self.horizon, 1),
            ("n_waypoints", self.n_waypoints, 1),
            ("image_size", self.image_size, 2),
            ("n_facets", self.n_facets, 8),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
        if not 0.0 < self.fov_deg < 180.0:
            raise InvalidInputError(f"fov_deg must lie in (0, 180), got {self.fov_deg!r}")
        lo, hi = self.radius_range
        if not 0.0 < lo <= hi:
            raise InvalidInputError(f"radius_range must satisfy 0 < low <= high, got {lo, hi}")
        # the camera must stay outside every visual prism while the drone is collision-free
        if self.circumscribed_radius(hi) >= hi + self.drone_radius:
            raise InvalidInputError("n_facets is too small for this drone_radius")
        x0, _, z0 = self.start
        if not (
            abs(x0) < self.tunnel_half_width - self.drone_radius
            and self.drone_radius < z0 < self.tunnel_height - self.drone_radius
        ):
            raise InvalidInputError(f"start {self.start} is not inside the tunnel")

    # ------------------------------------------------------------------ derived quantities

    @property
    def n_primitives(self) -> int:
        """Size of the motion-primitive library (25 by default)."""
        return len(self.offsets) ** 2

    @property
    def tan_half_fov(self) -> float:
        """tan(fov / 2): the image plane at unit depth spans [-tan, tan] in x and z."""
        return math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def advance(self) -> float:
        """Distance advanced in y by one primitive (m)."""
        return self.speed * self.duration

    def circumscribed_radius(self, radius: float) -> float:
        """Circumradius of the regular ``n_facets``-gon whose apothem is ``radius``."""
        return radius / math.cos(math.pi / self.n_facets)

    @property
    def visible_y_range(self) -> tuple[float, float]:
        """y-range of the region the camera can ever see or the drone ever reach.

        Obstacles are clipped to it (they are "tall enough to span the tunnel"): cutting them
        outside it changes no depth pixel (beyond the far plane or behind the camera) and no
        collision (the drone never leaves it without first hitting a wall).
        """
        y0 = self.start[1]
        last_camera = y0 + (self.horizon - 1) * self.advance
        return (y0 - 2.0, last_camera + self.max_depth + 2.0)

    @property
    def clip_margin(self) -> float:
        """Obstacles extend this far (plus their radius) beyond the walls, floor and ceiling."""
        return 0.5
