"""The six citysim scenes: bounds, step sizes and map cells, plus what kind of city fills them.

Scenes 1-4 keep the sizes, altitude ranges, step sizes and cell sizes of the four records of
the published CityAVOS ``scenes.json``. Those records are in flipped frames (records 1-3 have
y and z negated, record 4 is raw AirSim NED), so they are re-centred here on the origin of
citysim's own ENU frame: the record's x extent (AirSim north) becomes the ENU y extent, its
y extent (east) the ENU x extent, and its z range becomes an altitude range above the ground.
Scenes 5 and 6 are avos's own choices inside the same size range (the published tasks name
scenes 5 and 6, which have no record).
"""
from __future__ import annotations

from dataclasses import dataclass

from avos_core.errors import AvosError
from avos_core.types import SceneInfo


@dataclass(frozen=True)
class SceneSpec:
    """A scene's record (as `SceneInfo` fields) and the parameters of the city generated in it."""

    scene_id: str
    x_half: float  # ENU x extent / 2 (east-west), metres
    y_half: float  # ENU y extent / 2 (north-south), metres
    z_min: float
    z_max: float
    step_x: float
    step_z: float
    x_interval: float
    z_interval: float
    x_interval_s: float
    z_interval_s: float
    source: str  # where the numbers come from
    block: tuple[float, float] = (50.0, 80.0)  # block edge length range (between road centre lines)
    floors: tuple[int, int] = (2, 8)  # building floor count range (ground floor 4.5 m, others 3.5 m)
    margin: float = 50.0  # city generated this far beyond the bounds, so edge views show city, not void
    kinds: tuple[float, float, float] = (0.65, 0.2, 0.15)  # weights of block kinds: buildings, parking, park
    step_limit: int = 40

    def info(self) -> SceneInfo:
        return SceneInfo(
            scene_id=self.scene_id, x_min=-self.x_half, x_max=self.x_half, y_min=-self.y_half, y_max=self.y_half,
            z_min=self.z_min, z_max=self.z_max, step_x=self.step_x, step_z=self.step_z, step_limit=self.step_limit,
            x_interval=self.x_interval, z_interval=self.z_interval,
            x_interval_s=self.x_interval_s, z_interval_s=self.z_interval_s,
        )

    @property
    def area_m2(self) -> float:
        return 4.0 * self.x_half * self.y_half


SCENES: dict[str, SceneSpec] = {
    "1": SceneSpec("1", 35.0, 40.0, 1.0, 16.0, 10.0, 5.0, 5.0, 5.0, 1.0, 1.0,
                   source="CityAVOS scenes.json record 1 (80 x 70 m, z 1..16)",
                   block=(48.0, 56.0), floors=(2, 5), kinds=(0.8, 0.2, 0.0)),
    "2": SceneSpec("2", 90.0, 95.0, 1.0, 16.0, 10.0, 5.0, 10.0, 10.0, 1.0, 1.0,
                   source="CityAVOS scenes.json record 2 (190 x 180 m, z 1..16)",
                   block=(55.0, 75.0), floors=(2, 6), kinds=(0.55, 0.3, 0.15)),
    "3": SceneSpec("3", 180.0, 115.0, 1.0, 51.0, 20.0, 10.0, 10.0, 10.0, 5.0, 5.0,
                   source="CityAVOS scenes.json record 3 (230 x 360 m, z 1..51)",
                   block=(60.0, 90.0), floors=(3, 14), kinds=(0.7, 0.15, 0.15)),
    "4": SceneSpec("4", 120.0, 210.0, 0.0, 110.0, 10.0, 5.0, 5.0, 5.0, 1.0, 1.0,
                   source="CityAVOS scenes.json record 4 (420 x 240 m, NED z -110..0)",
                   block=(60.0, 90.0), floors=(3, 20), kinds=(0.6, 0.2, 0.2), margin=60.0),
    "5": SceneSpec("5", 60.0, 50.0, 1.0, 31.0, 10.0, 5.0, 5.0, 5.0, 1.0, 1.0,
                   source="avos choice (120 x 100 m, z 1..31): a small scene",
                   block=(50.0, 65.0), floors=(2, 7), kinds=(0.55, 0.25, 0.2)),
    "6": SceneSpec("6", 150.0, 110.0, 1.0, 51.0, 20.0, 10.0, 10.0, 10.0, 5.0, 5.0,
                   source="avos choice (300 x 220 m, z 1..51): a large scene",
                   block=(60.0, 85.0), floors=(3, 14), kinds=(0.6, 0.2, 0.2)),
}


def scene_spec(scene_id: str) -> SceneSpec:
    spec = SCENES.get(str(scene_id))
    if spec is None:
        raise AvosError(f"citysim has no scene {scene_id!r}; valid: {', '.join(SCENES)}")
    return spec


def scene_info(scene_id: str) -> SceneInfo:
    """The `SceneInfo` (bounds, steps, map cells) of a citysim scene."""
    return scene_spec(scene_id).info()
