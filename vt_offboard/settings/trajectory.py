"""``[trajectory]``: the reference's settings (z-up, metres): which route and its sizes
(:class:`TrajectorySettings`)."""

from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from sitl_mock.declare import setting, settings_of
from vt_offboard.errors import ConfigError
from vt_offboard.settings.base import Checked
from vt_offboard.settings.build import TRAJECTORIES, build_trajectory, check_text_file
from vt_offboard.trajectory import Trajectory

if typing.TYPE_CHECKING:
    pass


@dataclass(frozen=True)
class TrajectorySettings(Checked):
    """The reference trajectory (z-up, metres); ``trajectory`` None: the command's default."""

    TITLE: ClassVar[str] = "reference trajectory (z-up, metres)"

    trajectory: tuple[str, ...] | None = setting(
        None,
        f"reference ({', '.join(TRAJECTORIES)}): the paper's p_d, hover, circle, lissajous "
        "(figure-eight) or 'waypoints FILE' (or waypoints with --waypoints FILE)",
        metavar=("NAME", "FILE"),
    )
    waypoints: str | None = setting(
        None, "waypoint file: one 'x y z' per line (m, z-up)", metavar="FILE"
    )
    altitude: float = setting(1.0, "altitude of hover/circle/lissajous", "m", ge=-100, le=1000)
    radius: float = setting(1.0, "circle radius / figure-eight size", "m", gt=0, le=1000)
    period: float = setting(10.0, "circle / figure-eight period", "s", gt=0, le=3600)
    speed: float = setting(0.5, "waypoint route cruise speed", "m/s", gt=0, le=100)

    #: the options each route reads; the others do not apply to it
    USES: ClassVar[Mapping[str, frozenset[str]]] = {
        "paper": frozenset(),
        "hover": frozenset({"altitude"}),
        "circle": frozenset({"altitude", "radius", "period"}),
        "lissajous": frozenset({"altitude", "radius", "period"}),
        "waypoints": frozenset({"waypoints", "speed"}),
    }

    def ignored(self, default: str | None = "paper") -> list[str]:
        """The options set away from their defaults that the route does not read (``default``
        None: no route at all), e.g. ``--altitude`` for the paper's, ``--waypoints`` without
        ``--trajectory waypoints``: the command warns of them."""
        name = (self.trajectory or (default,))[0] if self.trajectory or default else None
        uses = self.USES.get(name or "", frozenset())
        base = TrajectorySettings()
        return [
            s.option
            for s in settings_of(TrajectorySettings)
            if s.name != "trajectory"
            and s.name not in uses
            and getattr(self, s.name) != getattr(base, s.name)
        ]

    def trajectory_kwargs(self, default: str = "paper") -> dict[str, Any]:
        """The keyword arguments of :func:`build_trajectory` (stored in the logs too); a named
        waypoint file must exist and be text."""
        words = self.trajectory or (default,)
        waypoints = self.waypoints
        if len(words) > 2 or (len(words) == 2 and words[0] != "waypoints"):
            raise ConfigError("--trajectory takes a name, or 'waypoints FILE'")
        if len(words) == 2:
            waypoints = words[1]
        name = words[0]
        if name not in TRAJECTORIES:
            raise ConfigError(
                f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}"
            )
        if name == "waypoints" and waypoints:
            check_text_file(waypoints, "waypoint file")
        return {
            "name": name,
            "waypoints_file": waypoints,
            "altitude_m": self.altitude,
            "radius_m": self.radius,
            "period_s": self.period,
            "speed_m_s": self.speed,
        }

    def build(self, default: str = "paper") -> Trajectory:
        """The trajectory these settings describe."""
        return build_trajectory(**self.trajectory_kwargs(default))
