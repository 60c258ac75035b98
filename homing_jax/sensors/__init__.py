"""homing_jax.sensors: ray-cast camera, lidar, retina and the DQN observation.

``raycast`` intersects rays with the scene's primitives (``mj_ray`` semantics); ``camera``,
``lidar`` and ``retina`` build the robot's sensors on it; ``observation`` packs the DQN
report's uint8 frames.
"""

from homing_jax.sensors.camera import (
    Camera,
    CameraImage,
    CameraStatic,
    cast_camera,
    encode_grey,
    make_camera,
    render,
    render_grey_u8,
    shading_caster,
)
from homing_jax.sensors.grid import cast_grid, cast_grid_coded, cast_grid_lit, cast_grid_payload
from homing_jax.sensors.lidar import Lidar, LidarHyper, LidarStatic, beam_angles, make_lidar, scan
from homing_jax.sensors.observation import (
    DqnObserver,
    DqnObsStatic,
    decode_frame,
    encode_frame,
    make_dqn_observer,
    observe,
    observe_parts,
    stack_push,
    stack_reset,
)
from homing_jax.sensors.raycast import (
    NO_HIT,
    CasterSpec,
    Hits,
    UnsupportedGeomError,
    cast_rays,
    make_caster_spec,
)
from homing_jax.sensors.retina import RetinaStatic, hue_mask, retina, rgb_to_hsv

__all__ = [
    "NO_HIT",
    "Camera",
    "CameraImage",
    "CameraStatic",
    "CasterSpec",
    "DqnObsStatic",
    "DqnObserver",
    "Hits",
    "Lidar",
    "LidarHyper",
    "LidarStatic",
    "RetinaStatic",
    "UnsupportedGeomError",
    "beam_angles",
    "cast_camera",
    "cast_grid",
    "cast_grid_coded",
    "cast_grid_lit",
    "cast_grid_payload",
    "cast_rays",
    "decode_frame",
    "encode_frame",
    "encode_grey",
    "hue_mask",
    "make_camera",
    "make_caster_spec",
    "make_dqn_observer",
    "make_lidar",
    "observe",
    "observe_parts",
    "render",
    "render_grey_u8",
    "shading_caster",
    "retina",
    "rgb_to_hsv",
    "scan",
    "stack_push",
    "stack_reset",
]
