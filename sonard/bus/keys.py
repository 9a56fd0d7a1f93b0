"""The Zenoh key space (interfaces.md section 6): ``sonard/<robot_id>/<name>``."""

from __future__ import annotations

from dataclasses import dataclass

# names of the keys the daemon publishes, in the order of the spec table
OUT_KEYS: tuple[str, ...] = (
    "lines",
    "pose",
    "confidence",
    "map",
    "faults",
    "safety/stop",
    "status",
    "echoes",
)
IN_KEYS: tuple[str, ...] = ("odom", "laser")
# queryables: ``map`` (the current map), ``faults`` (history) and ``pose/reset`` (an addition
# documented in docs/zenoh.md: it is not a publication key of the spec)
QUERY_KEYS: tuple[str, ...] = ("map", "faults", "pose/reset")


@dataclass(frozen=True, slots=True)
class Keys:
    """Every key of one robot; ``Keys("robot").pose == "sonard/robot/pose"``."""

    robot_id: str = "robot"

    @property
    def prefix(self) -> str:
        return f"sonard/{self.robot_id}"

    def key(self, name: str) -> str:
        return f"{self.prefix}/{name}"

    @property
    def all(self) -> str:
        """A key expression matching every key of this robot."""
        return f"{self.prefix}/**"

    @property
    def lines(self) -> str:
        return self.key("lines")

    @property
    def pose(self) -> str:
        return self.key("pose")

    @property
    def confidence(self) -> str:
        return self.key("confidence")

    @property
    def map(self) -> str:
        return self.key("map")

    @property
    def faults(self) -> str:
        return self.key("faults")

    @property
    def safety_stop(self) -> str:
        return self.key("safety/stop")

    @property
    def status(self) -> str:
        return self.key("status")

    @property
    def echoes(self) -> str:
        return self.key("echoes")

    @property
    def odom(self) -> str:
        return self.key("odom")

    @property
    def laser(self) -> str:
        return self.key("laser")

    @property
    def pose_reset(self) -> str:
        return self.key("pose/reset")

    def name_of(self, key: str) -> str:
        """The short name (``pose``) of a full key of this robot, or the key itself."""
        p = self.prefix + "/"
        return key[len(p) :] if key.startswith(p) else key
