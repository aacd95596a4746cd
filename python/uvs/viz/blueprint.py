"""The dashboard layout (a Rerun 0.41 blueprint) and the entity paths it is built on.

Layout: left column, the camera image (rendered frame, detected corners and centroid, desired
features, actual and desired feature trails) above the 3-D scene (the Gen3 from its URDF moved by
the joint transforms, PyBullet's link frames, the camera frustum with the image in it); right
column, time series: image errors, area/depth error, observer error, normalised parameter
estimates, joint torques, the Lyapunov function and the vision status (1 while the marker is
seen), above the event log (marker lost / found, occlusions, controller errors, interruptions).
Series are named (u / v, joint names, parameter names). The 3-D view opens on the whole arm and
the camera. Sim time (timeline ``sim``) is the x axis.
"""

from __future__ import annotations

import rerun.blueprint as rrb

__all__ = ["TIMELINE", "PATHS", "PLOT_GROUPS", "EYE_POSITION", "EYE_TARGET", "make_blueprint"]

#: The timeline every temporal datum is logged on: simulated time, in seconds.
TIMELINE = "sim"

#: Entity paths of the dashboard.
PATHS = {
    "world": "world",
    "robot": "world/robot",  # URDF geometry (prefix of Rerun's URDF loader)
    "joints": "world/robot/joint_transforms",  # named-frame joint transforms, every frame
    "base": "world/robot/base_pose",  # static: tf#/world -> URDF root frame
    "links": "world/links",  # PyBullet's link frames (axes), world/links/<link>
    "camera": "world/camera",  # Transform3D (extrinsics) + Pinhole (intrinsics)
    "image": "world/camera/image",  # rr.Image; children drawn over it
    "corners": "world/camera/image/corners",
    "outline": "world/camera/image/outline",
    "centroid": "world/camera/image/centroid",
    "desired": "world/camera/image/desired",
    "trail_actual": "world/camera/image/trail_actual",
    "trail_desired": "world/camera/image/trail_desired",
    "targets": "world/targets",  # 3-D points of interest (e.g. the true marker corners)
    "plots": "plots",
    "events": "events",
}

#: Time-series panels: (title, sub-path under plots/). ``Dashboard.log_scalars`` puts a key
#: "image_error/u" under plots/image_error/u, so it lands in the "Image errors" panel.
PLOT_GROUPS = (
    ("Image errors (px)", "image_error"),
    ("Area / depth error", "area_error"),
    ("Observer error", "observer_error"),
    ("Parameter estimates (normalised)", "estimates"),
    ("Joint torques (N·m)", "torque"),
    ("Lyapunov function V", "lyapunov"),
    ("Vision (1 = marker seen)", "vision"),
)

#: Where the 3-D view's eye starts (world frame, m): the Gen3 (base at the origin, about 1.2 m
#: tall when stretched) and the scenarios' camera, seen from the side and above.
EYE_POSITION = (1.8, -2.1, 1.45)
EYE_TARGET = (0.3, -0.05, 0.85)


def make_blueprint(robot_name: str = "gen3_kinova") -> rrb.Blueprint:
    """The dashboard layout described in the module docstring (``robot_name``: the URDF's
    robot name, whose collision geometry is hidden)."""
    plots = [
        rrb.TimeSeriesView(name=title, origin=f"{PATHS['plots']}/{sub}")
        for title, sub in PLOT_GROUPS
    ]
    left = rrb.Vertical(
        rrb.Spatial2DView(name="Camera", origin=PATHS["image"]),
        rrb.Spatial3DView(
            name="Scene",
            origin="/",
            contents=["+ /world/**", f"- /{PATHS['robot']}/{robot_name}/collision_geometries/**"],
            eye_controls=rrb.EyeControls3D(
                position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0)
            ),
        ),
        row_shares=[1, 1],
    )
    right = rrb.Vertical(
        rrb.Grid(*plots, grid_columns=2),
        rrb.TextLogView(name="Events", origin=PATHS["events"]),
        row_shares=[5, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[2, 3]),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=True,
    )
