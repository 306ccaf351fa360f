"""The render-only scene the videos draw: the arm's model dressed as a studio.

:func:`scene_model` adds to the MJCF of an arm a plain back wall, a floor with a faint grid, a stand at the
shoulder and a faint ghost of the arm at ``q = 0`` (the upright target); none of it moves, has mass or collides.
:func:`fit_tessellation` gives its round geoms the facets a frame needs (software OpenGL pays for every triangle).
It imports ``mujoco`` inside its functions, after the OpenGL backend is chosen (:mod:`acrobot_mj.viz.gl`).
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_mj.viz.options import CAMERA, MIN_SIZE

__all__ = ["scene_model", "fit_tessellation"]

# the render-only scene (scene_model); colours are sRGB in [0, 1]
WALL_RGB = (0.70, 0.72, 0.76)  #: the back wall's material (lit by the model's lights; no texture, no skybox)
WALL_BEHIND = 0.7  #: the wall is this many camera distances behind the arm's plane
WALL_ASPECT = 3.0  #: the wall fills frames up to this width / height
FLOOR_RGB = (0.90, 0.91, 0.92)  #: floor colour
GRID_RGB = (0.74, 0.76, 0.80)  #: floor grid lines, every GRID_STEP
GRID_STEP = 0.5  #: floor grid spacing [m]
FLOOR_EMISSION = 0.3  #: the floor's own light (a grazing view of a lit plane is dark otherwise)
FLOOR_GAP = 0.4  #: the floor is this far below the lowest point the arm can reach [m]
STAND_RGB = (0.36, 0.38, 0.42)  #: the stand that holds the shoulder
GHOST_ALPHA = 0.25  #: opacity of the ghost of the arm at q = 0 (the upright target), in the links' colours
GHOST_DEPTH = 0.35  #: the ghost is drawn this far behind the arm's plane [m] (never in front of a link)
#: largest gap [pixels] between the outline of a round geom (sphere, capsule, cylinder) and the polygon it is drawn
#: with: sets its facets (fit_tessellation)
FACET_GAP = 0.1
MIN_SLICES, MAX_SLICES = 8, 28  #: facets around a round geom (28: MuJoCo's default)


def scene_model(arm, *, fixed_cameras: bool = False, frame: tuple[int, int] | None = None) -> "mujoco.MjModel":
    """The model the videos draw: :func:`acrobot_mj.arm.mjcf.mjcf` of ``arm`` with render-only scenery.

    Added to the world body (none of it moves, has mass or collides: ``contype = conaffinity = 0``): a plain back
    wall WALL_BEHIND x the camera distance behind the arm, a floor FLOOR_GAP [m] below the arm's reach with a faint
    grid every GRID_STEP [m] up to the wall, a stand from the floor up to the shoulder behind the arm, and a faint
    ghost of the arm at ``q = 0`` (the upright target) GHOST_DEPTH [m] behind the arm's plane. The arm's bodies,
    joints and inertias are those of the physics model, so its mass matrix, bias forces and accelerations are the
    same bit for bit. The wall replaces the skybox.
    ``fixed_cameras`` as in :func:`~acrobot_mj.arm.mjcf.mjcf` (the two-link models of
    :func:`acrobot_mj.arm.model.mjcf` keep the paper's framing).
    ``frame`` = (width, height) [pixels] of the frames to draw: the offscreen buffer is made exactly that size
    when it fits in the MJCF's (software OpenGL clears and resolves the whole multisampled buffer every frame);
    a larger frame keeps the MJCF's buffer, which :func:`~acrobot_mj.viz.options.check_options` then refuses.
    """
    import mujoco

    from acrobot_mj.arm.mjcf import mjcf  # MUJOCO_GL: mujoco loads when the scene is made, after the OpenGL backend is chosen

    spec = mujoco.MjSpec.from_string(mjcf(arm, fixed_cameras=fixed_cameras))
    buffer = spec.visual.global_
    if frame is not None and MIN_SIZE <= frame[0] <= buffer.offwidth and MIN_SIZE <= frame[1] <= buffer.offheight:
        buffer.offwidth, buffer.offheight = int(frame[0]), int(frame[1])
    cam = spec.camera(CAMERA)
    distance = float(np.linalg.norm(cam.pos))  # [m] from the camera to the arm's plane
    wall_y = WALL_BEHIND * distance  # [m]
    half_h = 1.1 * (distance + wall_y) * math.tan(math.radians(cam.fovy) / 2)  # the wall fills the view ...
    half_w = WALL_ASPECT * half_h  # ... up to this aspect ratio
    floor = -(arm.reach + FLOOR_GAP)  # [m]
    tex2d, builtin = mujoco.mjtTexture.mjTEXTURE_2D, mujoco.mjtBuiltin
    spec.add_texture(name="grid", type=tex2d, builtin=builtin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=FLOOR_RGB, rgb2=FLOOR_RGB, markrgb=GRID_RGB, width=256, height=256)
    rgb = mujoco.mjtTextureRole.mjTEXROLE_RGB
    spec.add_material(name="wall", rgba=[*WALL_RGB, 1.0], specular=0.0, shininess=0.0)
    grid = spec.add_material(name="floor", texuniform=True, texrepeat=[0.5 / GRID_STEP] * 2, emission=FLOOR_EMISSION,
                             specular=0.0, shininess=0.0)
    grid.textures[rgb] = "grid"
    spec.add_material(name="stand", rgba=[*STAND_RGB, 1.0], specular=0.2)
    world, plane, box = spec.worldbody, mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_BOX
    static = {"contype": 0, "conaffinity": 0, "group": 0}
    # plane size[2] is the spacing of the quads a plane is drawn with: a few large quads are the fastest
    world.add_geom(name="wall", type=plane, size=[half_w, half_h, half_h], pos=[0, wall_y, 0],
                   euler=[math.pi / 2, 0, 0], material="wall", **static)
    near = -0.5 * distance  # [m]: the floor starts behind the camera
    world.add_geom(name="floor", type=plane, size=[half_w, (wall_y - near) / 2, half_w / 4],
                   pos=[0, (wall_y + near) / 2, floor], material="floor", **static)
    world.add_geom(name="stand_post", type=box, size=[0.05, 0.05, -floor / 2], pos=[0, 0.22, floor / 2],
                   material="stand", **static)
    world.add_geom(name="stand_foot", type=box, size=[0.45, 0.3, 0.04], pos=[0, 0.22, floor + 0.04],
                   material="stand", **static)
    z = 0.0
    for i, link in enumerate(arm.links):  # each link's capsule, in its own colour made faint, stacked upright
        geom = spec.geom(f"link{i + 1}")
        ghost = spec.add_material(name=f"ghost{i + 1}", rgba=[*spec.material(geom.material).rgba[:3], GHOST_ALPHA],
                                  specular=0.0)
        world.add_geom(name=ghost.name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=geom.size,
                       fromto=[0, GHOST_DEPTH, z, 0, GHOST_DEPTH, z + link.length], material=ghost.name, **static)
        z += link.length
    return spec.compile()


def fit_tessellation(model, data, cam_pos, cam_mat, focal: float) -> tuple[int, int]:
    """Set ``model.vis.quality`` numslices and numstacks to the fewest facets that draw every round geom and site
    (sphere, capsule, ellipsoid, cylinder) within FACET_GAP pixels of its true outline, as the pinhole camera at
    ``cam_pos`` [m] with orientation ``cam_mat`` (3x3, row-major) and focal length ``focal`` [pixels] sees them
    where ``data`` places them (a polygon of n sides is at most r (1 - cos(pi / n)) inside a circle of radius r).
    Software OpenGL spends much of a frame on the tiny triangles of finely tessellated thin links.
    Returns (numslices, numstacks); call before the rendering context is made (it builds the shapes once).
    """
    import mujoco

    rounds = (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_ELLIPSOID,
              mujoco.mjtGeom.mjGEOM_CYLINDER)
    geoms = np.isin(model.geom_type, rounds)
    sites = np.isin(model.site_type, rounds)
    pos = np.vstack([data.geom_xpos[geoms], data.site_xpos[sites]])
    types = np.concatenate([model.geom_type[geoms], model.site_type[sites]])
    size = np.vstack([model.geom_size[geoms], model.site_size[sites]])
    radius = np.where(types == mujoco.mjtGeom.mjGEOM_ELLIPSOID, size.max(axis=1), size[:, 0])  # [m]
    slices = MIN_SLICES
    if len(pos):
        depth = -((pos - np.asarray(cam_pos)) @ np.asarray(cam_mat).reshape(3, 3))[:, 2] - radius  # [m], nearest point
        if np.any(depth <= 0):
            slices = MAX_SLICES
        else:
            r = float(np.max(focal * radius / depth))  # [pixels]
            if r > FACET_GAP:
                slices = math.ceil(math.pi / math.acos(1.0 - FACET_GAP / r))
    slices = min(MAX_SLICES, max(MIN_SLICES, slices))
    stacks = 2 * math.ceil(slices / 4)  # the same angle per facet along a half circle
    model.vis.quality.numslices, model.vis.quality.numstacks = slices, stacks
    return slices, stacks
