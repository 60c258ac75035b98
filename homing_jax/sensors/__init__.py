"""homing_jax.sensors: ray-cast camera, lidar, retina and the DQN observation.

One API per sensor: ``make_camera`` / ``render``, ``make_lidar`` / ``scan``, ``retina``, and
the DQN report's uint8 frames (``observation``, target pixels found by colour in
``target_colour``); ``raycast`` is the exact caster with
``mujoco.mj_ray`` semantics that they are tested against; ``views`` renders what one robot sees
as host arrays for pictures. How a level sensor is cast (the 2.5-D grid backend in ``_grid`` /
``_grid_shading``, its column reduction, the shading caster per platform) is chosen inside the
sensors and is not part of this API.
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
)
from homing_jax.sensors.lidar import (
    Lidar,
    LidarHyper,
    LidarStatic,
    beam_angles,
    cast_lidar,
    make_lidar,
    scan,
)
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
from homing_jax.sensors.views import RobotView, robot_view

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
    "RobotView",
    "UnsupportedGeomError",
    "beam_angles",
    "cast_camera",
    "cast_lidar",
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
    "retina",
    "rgb_to_hsv",
    "robot_view",
    "scan",
    "stack_push",
    "stack_reset",
]
