"""Visual inspection of a cell in meshcat: the public API of the ``viz`` layer.

The pieces live in ``viewer`` (live and offline viewers), ``geometry`` (colours, camera,
primitives), ``arm`` (the arm through Pinocchio's ``MeshcatVisualizer``, the animation),
``scene`` (head, beams, panel, normal, targets), ``build`` (the whole scene),
``program`` (a corrected program), ``hover`` (the targets' ids on hover in a static page) and
``render`` (static HTML, PNG by headless Chromium). The viewer is always passed in; nothing
keeps viewer state at module level.

Typical use::

    from drillnormal.viz import write_scene_html, render_png
    info = write_scene_html("cell.html", robot, q, surface_in_base=panel)
    render_png("cell.html", "cell.png", (1024, 768))

    with live_viewer() as viewer:          # the meshcat server subprocess ends with the block
        build_scene(viewer, robot, q, surface_base=panel, play=True)
        print(viewer.url())
"""

from .arm import MESH_MODES, ArmView, correction_animation, interpolate_path
from .build import CAMERA_VIEWS, SceneInfo, build_scene, cell_camera, tool_camera
from .geometry import Camera, Palette, hex_color, panel_mesh
from .program import build_program_scene, focus_index, targets_from_run
from .render import (
    BrowserError,
    find_chromium,
    legend_html,
    program_page,
    render_png,
    scene_page,
    write_program_html,
    write_scene_html,
)
from .scene import BEAM_STATUSES, WARNING_STATUSES, BeamView, DrillTarget, beam_views, target_color
from .viewer import OfflineWindow, live_viewer, offline_viewer, shutdown_viewer

__all__ = [
    "ArmView",
    "BEAM_STATUSES",
    "BeamView",
    "BrowserError",
    "CAMERA_VIEWS",
    "Camera",
    "DrillTarget",
    "MESH_MODES",
    "OfflineWindow",
    "Palette",
    "SceneInfo",
    "WARNING_STATUSES",
    "beam_views",
    "build_program_scene",
    "build_scene",
    "cell_camera",
    "correction_animation",
    "find_chromium",
    "focus_index",
    "hex_color",
    "interpolate_path",
    "legend_html",
    "live_viewer",
    "offline_viewer",
    "panel_mesh",
    "program_page",
    "render_png",
    "scene_page",
    "shutdown_viewer",
    "target_color",
    "targets_from_run",
    "tool_camera",
    "write_program_html",
    "write_scene_html",
]
