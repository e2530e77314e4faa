"""The meshcat scene: what is sent to the viewer, checked against independent computations.

A recording fake viewer (same ``__getitem__``/``set_object``/``set_transform``/``set_property``/
``set_animation`` interface and path rules as ``meshcat.Visualizer``) needs no server; one test
runs a real ``meshcat.Visualizer`` (zmq server subprocess) and checks it is shut down.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import pytest
from meshcat.path import Path as MeshcatPath

from drillnormal.cli.main import main
from drillnormal.errors import DrillNormalError, InputError
from drillnormal.io.programfile import DrillProgram
from drillnormal.program.correct import correct_program
from drillnormal.robots import load_cell
from drillnormal.spatial import abc_from_rotation
from drillnormal.surfaces import Cylinder, Plane, Sphere
from drillnormal.viz import (
    BrowserError,
    Camera,
    OfflineWindow,
    Palette,
    beam_views,
    build_program_scene,
    build_scene,
    hex_color,
    live_viewer,
    panel_mesh,
    render_png,
    target_color,
)
from drillnormal.workpiece import parse_surface, surface_in_tool


class Recording:
    """Everything a scene sent, by absolute path."""

    def __init__(self) -> None:
        self.objects: dict[str, object] = {}
        self.transforms: dict[str, np.ndarray] = {}
        self.properties: dict[tuple[str, str], object] = {}
        self.animations: list[tuple[object, bool, int]] = []


class FakeWindow:
    """Receives raw commands (pinocchio sends Collada meshes this way)."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec

    def send(self, command) -> None:
        data = command.lower()
        self.rec.objects[data["path"]] = command


class FakeViewer:
    """A recording stand-in for ``meshcat.Visualizer``: no server, path rules of meshcat."""

    def __init__(self, rec: Recording | None = None, path: MeshcatPath | None = None) -> None:
        self.rec = rec or Recording()
        self.path = path or MeshcatPath(("meshcat",))
        self.window = FakeWindow(self.rec)

    def __getitem__(self, path: str) -> FakeViewer:
        return FakeViewer(self.rec, self.path.append(path))

    def set_object(self, geometry, material=None) -> None:
        self.rec.objects[self.path.lower()] = (geometry, material)

    def set_transform(self, matrix=None) -> None:
        self.rec.transforms[self.path.lower()] = (
            np.eye(4) if matrix is None else np.array(matrix, dtype=float)
        )

    def set_property(self, key, value) -> None:
        self.rec.properties[(self.path.lower(), key)] = value

    def set_animation(self, animation, play=True, repetitions=1) -> None:
        self.rec.animations.append((animation, play, repetitions))

    def get_image(self):  # pinocchio checks that it exists
        raise NotImplementedError


def pose_of(rec: Recording, path: str, root: str = "/meshcat") -> np.ndarray:
    """Pose of a node relative to ``root``: the product of the transforms below the root."""
    parts = path[len(root) :].strip("/").split("/")
    T = np.eye(4)
    for k in range(1, len(parts) + 1):
        T = T @ rec.transforms.get(root + "/" + "/".join(parts[:k]), np.eye(4))
    return T


def line_points(rec: Recording, path: str) -> np.ndarray:
    """The two end points (2, 3) of a line node, in its parent's coordinates."""
    obj, material = rec.objects[path]
    assert isinstance(obj, mg.LineSegments) and material is None
    return np.asarray(obj.geometry.position, dtype=float).T


def line_color(rec: Recording, path: str) -> int:
    obj, _ = rec.objects[path]
    return obj.material.color


@pytest.fixture(scope="module")
def ur10():
    return load_cell("ur10")


@pytest.fixture(scope="module")
def kr210():
    return load_cell("kr210")


def tilted_plane(robot, q, spec="plane:tilt_deg=4,azimuth_deg=30,offset_mm=1.5"):
    T = robot.fk_tool(q)
    return parse_surface(spec).transformed(T.rotation, T.translation)


def test_beam_end_points_are_the_forward_model_spots(ur10):
    q = ur10.q_home
    surface = tilted_plane(ur10, q)
    fake = FakeViewer()
    info = build_scene(fake, ur10, q, surface_base=surface, animate=False, correct=False)
    T = ur10.fk_tool(q)
    head = ur10.head
    s_tool = surface_in_tool(surface, T)
    h = head.readings(s_tool)
    assert np.all(np.isfinite(h))
    M = pose_of(fake.rec, "/meshcat/measurement")
    np.testing.assert_allclose(M, T.homogeneous, atol=1e-12)
    for i in range(4):
        start, end = line_points(fake.rec, f"/meshcat/measurement/beams/P{i + 1}/line")
        np.testing.assert_allclose(start, head.origins[i], atol=1e-12)
        np.testing.assert_allclose(end, head.origins[i] + h[i] * head.directions[i], atol=1e-9)
        end_base = M[:3, :3] @ end + M[:3, 3]
        # independently: the spot lies on the panel, in the base frame
        assert abs((end_base - surface.point) @ surface.normal) < 1e-9
        spot = pose_of(fake.rec, f"/meshcat/measurement/spots/P{i + 1}")[:3, 3]
        np.testing.assert_allclose(spot, end_base, atol=1e-9)
        tube = pose_of(fake.rec, f"/meshcat/measurement/beams/P{i + 1}/tube")
        start_base = M[:3, :3] @ start + M[:3, 3]
        np.testing.assert_allclose(
            tube[:3, 3], (start_base + end_base) / 2, atol=1e-9
        )  # cylinder centred on the beam
        np.testing.assert_allclose(
            tube[:3, 1], (end_base - start_base) / np.linalg.norm(end_base - start_base), atol=1e-9
        )
        assert line_color(fake.rec, f"/meshcat/measurement/beams/P{i + 1}/line") == hex_color(
            Palette().beam_ok
        )
    assert [b.status for b in info.beams] == ["ok"] * 4


def test_beam_status_colours_and_ends(kr210):
    head = kr210.head
    h = np.array([0.035, 0.060, np.nan, 0.030])  # ok, read out of range, missing, ok
    fake = FakeViewer()
    palette = Palette()
    info = build_scene(fake, kr210, kr210.q_home, readings=h, animate=False)
    assert [b.status for b in info.beams] == ["ok", "out_of_range", "missing", "ok"]
    colours = [line_color(fake.rec, f"/meshcat/measurement/beams/P{i}/line") for i in (1, 2, 3, 4)]
    assert colours == [
        hex_color(palette.beam_ok),
        hex_color(palette.beam_out_of_range),
        hex_color(palette.beam_missing),
        hex_color(palette.beam_ok),
    ]
    _, end3 = line_points(fake.rec, "/meshcat/measurement/beams/P3/line")
    np.testing.assert_allclose(
        end3, head.origins[2] + head.sensor.range_max * head.directions[2], atol=1e-12
    )
    _, end2 = line_points(fake.rec, "/meshcat/measurement/beams/P2/line")
    np.testing.assert_allclose(end2, head.origins[1] + 0.060 * head.directions[1], atol=1e-12)
    assert "/meshcat/measurement/spots/P3" not in fake.rec.objects  # no spot without a reading
    assert info.estimate is not None and info.estimate.status[0].startswith(
        "failed"
    )  # two readings short
    assert (
        "/meshcat/normal/shaft" not in fake.rec.objects
        and "/meshcat/tool_axis/after/shaft" not in fake.rec.objects
    )


def test_out_of_range_by_the_forward_model():
    head = load_cell("kr210").head
    far = Plane(
        [0.0, 0.0, 0.030], [0.0, 0.0, -1.0]
    )  # 30 mm beyond the tip: beams longer than 50 mm
    beams = beam_views(head, surface_tool=far)
    t = head.distances(far)
    assert [b.status for b in beams] == ["out_of_range"] * 4
    for b, ti in zip(beams, t):
        np.testing.assert_allclose(
            b.end_tool, b.start_tool + ti * head.directions[b.index - 1], atol=1e-12
        )
        assert np.isnan(b.reading)
    miss = Plane(
        [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    )  # parallel to the tool axis, behind the beams of P1
    statuses = [b.status for b in beam_views(head, surface_tool=miss)]
    assert "missing" in statuses


def test_arm_and_head_at_the_solved_configuration(ur10):
    q = ur10.q_home
    surface = tilted_plane(ur10, q, "plane:tilt_deg=3,azimuth_deg=-60")
    fake = FakeViewer()
    info = build_scene(fake, ur10, q, surface_base=surface)
    assert info.q_corrected is not None and info.T_base_corrected is not None
    # the solved configuration reaches the corrected pose (independent FK)
    T_sol = ur10.fk_tool(info.q_corrected)
    assert np.linalg.norm(T_sol.translation - info.T_base_corrected.translation) < 1e-6
    np.testing.assert_allclose(T_sol.rotation, info.T_base_corrected.rotation, atol=1e-5)
    # the tool axis after the correction is square to the panel, the tip did not move
    np.testing.assert_allclose(T_sol.rotation[:, 2], -surface.normal, atol=1e-5)
    np.testing.assert_allclose(T_sol.translation, ur10.fk_tool(q).translation, atol=1e-6)

    # static scene: every visual where an independent forward kinematics puts it at q
    model, vm = ur10.model, ur10.visual_model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    for obj in vm.geometryObjects:
        expected = (data.oMi[obj.parentJoint] * obj.placement).homogeneous
        np.testing.assert_allclose(
            pose_of(fake.rec, f"/meshcat/arm/visuals/{obj.name}"), expected, atol=1e-9
        )
    np.testing.assert_allclose(
        pose_of(fake.rec, "/meshcat/head"), ur10.fk_tool(q).homogeneous, atol=1e-12
    )

    # the animation: from q to the solved configuration, the head following the tool frame
    ((anim, play, repetitions),) = fake.rec.animations
    assert play is False and repetitions == 1
    clips = {path.lower(): clip for path, clip in anim.clips.items()}
    first = {
        obj.name: (data.oMi[obj.parentJoint] * obj.placement).translation.copy()
        for obj in vm.geometryObjects
    }
    pin.forwardKinematics(model, data, info.q_corrected)
    for obj in vm.geometryObjects:
        track = clips[f"/meshcat/arm/visuals/{obj.name}"].tracks["position"]
        np.testing.assert_allclose(track.values[0], first[obj.name], atol=1e-9)
        np.testing.assert_allclose(
            track.values[-1], (data.oMi[obj.parentJoint] * obj.placement).translation, atol=1e-9
        )
    head_track = clips["/meshcat/head"].tracks
    np.testing.assert_allclose(
        head_track["position"].values[0], ur10.fk_tool(q).translation, atol=1e-12
    )
    np.testing.assert_allclose(head_track["position"].values[-1], T_sol.translation, atol=1e-9)
    w, x, y, z = pin.Quaternion(T_sol.rotation).coeffs()[[3, 0, 1, 2]]
    qx, qy, qz, qw = head_track["quaternion"].values[-1]
    assert abs(abs(qw * w + qx * x + qy * y + qz * z) - 1.0) < 1e-9  # same rotation (q or -q)
    assert len(head_track["position"].frames) == 61


def test_normal_and_tool_axes(kr210):
    q = kr210.q_home
    surface = tilted_plane(kr210, q, "plane:tilt_deg=5,azimuth_deg=120,offset_mm=-2")
    fake = FakeViewer()
    info = build_scene(fake, kr210, q, surface_base=surface, animate=False, correct=False)
    T = kr210.fk_tool(q)
    arrow = pose_of(fake.rec, "/meshcat/normal")
    np.testing.assert_allclose(
        arrow[:3, 1], surface.normal, atol=1e-9
    )  # noise-free plane: the fit is exact
    # the arrow starts where the tool axis meets the panel
    p = arrow[:3, 3]
    assert abs((p - surface.point) @ surface.normal) < 1e-9
    assert np.linalg.norm(np.cross(p - T.translation, T.rotation[:, 2])) < 1e-9
    before = pose_of(fake.rec, "/meshcat/tool_axis/before")
    after = pose_of(fake.rec, "/meshcat/tool_axis/after")
    np.testing.assert_allclose(before[:3, 1], T.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(after[:3, 1], -surface.normal, atol=1e-9)
    np.testing.assert_allclose(after[:3, 3], T.translation, atol=1e-12)  # tilted about the tip
    assert info.q_corrected is None and not fake.rec.animations


@pytest.mark.parametrize(
    "surface",
    [
        Plane([0.1, 0.2, 0.3], [0.1, -0.2, 1.0]),
        Cylinder([0.0, 0.0, -0.5], [1.0, 0.3, 0.0], 0.5),
        Cylinder([0.0, 0.0, 0.7], [0.0, 1.0, 0.0], 0.7, convex=False),
        Sphere([0.0, 0.0, -0.4], 0.4),
        Sphere([0.0, 0.0, 0.9], 0.9, convex=False),
    ],
    ids=["plane", "cylinder", "concave-cylinder", "sphere", "concave-sphere"],
)
def test_panel_patch_lies_on_the_surface(surface):
    center = surface.point if isinstance(surface, Plane) else np.zeros(3)
    normal = surface.normal_at(center[None, :])[0]
    vertices, faces = panel_mesh(surface, center, normal, 0.1, cells=10)
    assert faces.shape == (200, 3) and faces.max() < len(vertices)
    if isinstance(surface, Plane):
        gap = (vertices - surface.point) @ surface.normal
    elif isinstance(surface, Cylinder):
        w = vertices - surface.axis_point
        gap = np.linalg.norm(w - np.outer(w @ surface.axis, surface.axis), axis=1) - surface.radius
    else:
        gap = np.linalg.norm(vertices - surface.center, axis=1) - surface.radius
    assert np.max(np.abs(gap)) < 1e-9
    assert np.linalg.norm(vertices.mean(axis=0) - center) < 0.02  # centred on the axis point
    assert np.max(np.linalg.norm(vertices - center, axis=1)) > 0.1  # and as wide as asked


def test_camera_projection_and_raw_properties():
    cam = Camera(eye=[2.0, -1.0, 1.5], target=[0.5, 0.2, 0.4], fov=np.deg2rad(50.0))
    px, depth = cam.project(np.array([cam.target]), 800, 600)
    np.testing.assert_allclose(px[0], [400.0, 300.0], atol=1e-9)
    np.testing.assert_allclose(depth[0], np.linalg.norm(cam.target - cam.eye))
    right, up, fwd = cam.basis()
    # a point at the top edge of the view, at the target's depth: half the vertical fov
    d = float(np.linalg.norm(cam.target - cam.eye))
    px, _ = cam.project(np.array([cam.target + up * d * np.tan(np.deg2rad(25.0))]), 800, 600)
    np.testing.assert_allclose(px[0], [400.0, 0.0], atol=1e-9)
    px, _ = cam.project(np.array([cam.target + right * 0.1]), 800, 600)
    assert px[0, 0] > 400.0 and abs(px[0, 1] - 300.0) < 1e-9
    assert up[2] > 0  # z is up on screen
    fake = FakeViewer()
    cam.apply(fake)
    x, y, z = cam.eye - cam.target
    assert fake.rec.properties[("/Cameras/default/rotated/<object>", "position")] == pytest.approx(
        [x, z, -y]
    )
    assert fake.rec.properties[("/Cameras/default/rotated/<object>", "fov")] == pytest.approx(50.0)
    for path in ("/meshcat", "/Grid", "/Axes"):
        np.testing.assert_allclose(fake.rec.transforms[path][:3, 3], -cam.target)
    with pytest.raises(InputError):
        Camera(eye=[0.0, 0.0, 2.0], target=[0.0, 0.0, 0.0])  # straight down: z cannot be up
    with pytest.raises(InputError):
        Camera(eye=[1.0, 0.0, 0.0], target=[1.0, 0.0, 0.0])


def test_arm_colour_and_mesh_modes(ur10):
    fake = FakeViewer()
    build_scene(
        fake, ur10, ur10.q_home, palette=Palette(arm=(0.8, 0.2, 0.6)), animate=False, camera=None
    )
    names = [o.name for o in ur10.visual_model.geometryObjects]
    for name in names:
        geometry, material = fake.rec.objects[f"/meshcat/arm/visuals/{name}"]
        assert isinstance(geometry, mg.TriangularMeshGeometry) and material.color == hex_color(
            (0.8, 0.2, 0.6)
        )
    assert not any(k[0].startswith("/Cameras") for k in fake.rec.properties)
    files = FakeViewer()
    build_scene(files, ur10, ur10.q_home, meshes="files", animate=False)
    assert type(files.rec.objects[f"/meshcat/arm/visuals/{names[0]}"]).__name__ == "DaeMeshGeometry"
    with pytest.raises(InputError):
        build_scene(FakeViewer(), ur10, ur10.q_home, meshes="stl")


def test_program_targets_by_status(ur10):
    T0 = ur10.fk_tool(ur10.q_home)
    xyz = T0.translation + np.array(
        [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [5.0, 0.0, 0.0]]
    )
    abc = np.tile(abc_from_rotation(T0.rotation), (4, 1))
    program = DrillProgram(("A", "B", "C/1", "far"), xyz, abc, ({},) * 4, ())
    surface = tilted_plane(ur10, ur10.q_home, "plane:tilt_deg=2,azimuth_deg=10")
    h = np.array([ur10.head.readings(surface_in_tool(surface, program.pose(i))) for i in range(4)])
    h[2, 1:3] = np.nan  # two readings lost: no normal
    h[3] = h[0]  # a normal, but 5 m out of reach
    run = correct_program(ur10, ur10.head, program, h)
    assert [t.status for t in run.targets] == ["ok", "ok", "no_normal", "out_of_reach"]
    fake = FakeViewer()
    palette = Palette()
    info, k = build_program_scene(fake, ur10, run, h, focus="B", camera="cell")
    assert k == 1
    expected = {
        "A": palette.target_ok,
        "B": palette.target_ok,
        "C_1": palette.target_warning,
        "far": palette.target_failed,
    }
    for name, rgb in expected.items():
        _, material = fake.rec.objects[f"/meshcat/targets/{name}/marker"]
        assert material.color == hex_color(rgb)
        np.testing.assert_allclose(
            fake.rec.transforms[f"/meshcat/targets/{name}/marker"][:3, 3],
            program.xyz[list(expected).index(name)],
        )
    assert (
        "/meshcat/targets/far/after" not in fake.rec.objects
        and "/meshcat/targets/A/after/shaft" in fake.rec.objects
    )
    # the focus is shown in full: its beams are those of its readings at its nominal joints
    _, end = line_points(fake.rec, "/meshcat/measurement/beams/P1/line")
    np.testing.assert_allclose(
        end, ur10.head.origins[0] + h[1, 0] * ur10.head.directions[0], atol=1e-12
    )
    np.testing.assert_allclose(
        pose_of(fake.rec, "/meshcat/head"),
        ur10.fk_tool(run.targets[1].q_nominal).homogeneous,
        atol=1e-12,
    )
    assert info.q_corrected is not None and len(fake.rec.animations) == 1
    assert target_color("iteration_cap", palette) == palette.target_failed


def test_input_errors(kr210):
    with pytest.raises(InputError):
        beam_views(kr210.head)
    with pytest.raises(InputError):
        build_scene(FakeViewer(), kr210, np.zeros(3))
    with pytest.raises(InputError):
        build_scene(FakeViewer(), kr210, kr210.q_home, camera="top")
    with pytest.raises(InputError):
        render_png("/nonexistent/page.html", "/tmp/x.png")
    with pytest.raises(DrillNormalError):
        OfflineWindow().get_image()


def test_render_png_without_a_browser_fails_clearly(tmp_path):
    page = tmp_path / "p.html"
    page.write_text("<html></html>")
    with pytest.raises(BrowserError):
        render_png(page, tmp_path / "p.png", browser=str(tmp_path / "no-such-chromium"))


class Tee:
    """A window sending every command to several windows (same objects, same uuids)."""

    def __init__(self, *windows) -> None:
        self.windows = windows

    def send(self, command) -> None:
        for w in self.windows:
            w.send(command)


def test_offline_page_equals_the_meshcat_server_page(kr210):
    offline = OfflineWindow()
    with live_viewer() as live:
        proc = live.window.server_proc
        assert proc.poll() is None
        both = meshcat.Visualizer(window=Tee(live.window, offline))
        info = build_scene(
            both, kr210, kr210.q_home, surface_base=tilted_plane(kr210, kr210.q_home)
        )
        served = live.static_html()
        assert info.q_corrected is not None
    assert proc.poll() is not None  # the server subprocess is gone after the block
    assert offline.get_scene() == served
    assert "MeshCat.Viewer" in served and offline.commands > 50


def test_live_viewer_is_shut_down_on_ctrl_c():
    with pytest.raises(KeyboardInterrupt):
        with live_viewer() as viewer:
            proc = viewer.window.server_proc
            raise KeyboardInterrupt
    assert proc.wait(timeout=5) is not None


def test_cli_view_html(tmp_path, capsys):
    out = tmp_path / "kr210.html"
    assert (
        main(
            [
                "view",
                "--cell",
                "kr210",
                "--surface",
                "cylinder:radius_mm=700,tilt_deg=3",
                "--html",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    text = out.read_text()
    assert "MeshCat.Viewer" in text and "drillnormal-legend" in text
    assert '"status": "ok"' in capsys.readouterr().out


def test_cli_view_live_for_a_duration(capsys):
    assert main(["view", "--cell", "kr210", "--duration", "0", "--no-animation"]) == 0
    assert "http://" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["view", "--cell", "kr210", "--program", "p.csv", "--html", "x.html"],
        ["view", "--cell", "kr210", "--q", "1,2,3", "--html", "x.html"],
        ["view", "--cell", "kr210", "--surface", "cone:tilt_deg=3", "--html", "x.html"],
        ["view", "--cell", "kr210", "--html", "/nonexistent/dir/x.html"],
        ["view", "--urdf", "robot.urdf", "--html", "x.html"],
    ],
    ids=["program-without-readings", "bad-q", "bad-surface", "bad-folder", "urdf-without-flange"],
)
def test_cli_view_input_errors(argv, capsys):
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_view_of_a_planned_program_draws_obstacles_and_deflection(tmp_path, monkeypatch, capsys):
    """``drillnormal view`` on the CSV of ``correct --posture stiffness`` on kr210_side: the
    cell's obstacles drawn, the targets coloured by deflection (green .. red, not by status),
    the tightest pair drawn, the whole cell in view, the figures in the legend's notes."""
    import csv

    import drillnormal.viz as viz
    from drillnormal.viz.scene import PLANNED_MARKER_RADIUS
    from test_program_config import program_of, tilted_readings, write_program_files

    rng = np.random.default_rng(3)
    robot = load_cell("kr210_side")
    qs = [
        np.clip(robot.q_home + rng.uniform(-0.4, 0.4, 6), robot.lower, robot.upper)
        for _ in range(5)
    ]
    program = program_of(robot, qs)
    write_program_files(tmp_path, program, tilted_readings(robot, len(qs), 1.0, rng))
    out = tmp_path / "c.csv"
    files = ["--cell", "kr210_side", "--readings", str(tmp_path / "m.csv")]
    assert main(["correct", *files, "--program", str(tmp_path / "p.csv"), "--out", str(out),
                 "--posture", "stiffness", "--quiet"]) == 0  # fmt: skip
    with open(out, newline="") as f:
        table = list(csv.DictReader(f))
    deflection = {r["id"]: float(r["deflection_um"]) for r in table if r["deflection_um"]}
    assert len(deflection) >= 3
    fake = FakeViewer()
    monkeypatch.setattr(viz, "offline_viewer", lambda: fake)
    pages, labels = [], []

    def page(viewer, legend, hover=()):
        pages.append(legend)
        labels.extend(hover)
        return "<p>"

    monkeypatch.setattr(viz, "scene_page", page)
    capsys.readouterr()
    assert main(["view", *files, "--program", str(out), "--html", str(tmp_path / "v.html")]) == 0
    notes = capsys.readouterr().out
    for name in ("jig_table", "frame_column"):
        assert f"/meshcat/obstacles/{name}" in fake.rec.objects
    low, high = min(deflection, key=deflection.get), max(deflection, key=deflection.get)
    colours = {}
    for tid in deflection:
        geometry, material = fake.rec.objects[f"/meshcat/targets/{tid}/marker"]
        assert geometry.radius == PLANNED_MARKER_RADIUS
        colours[tid] = int(material.color)
    green, red = colours[low], colours[high]
    assert (green >> 8) & 0xFF > (green >> 16) and (red >> 16) > (red >> 8) & 0xFF  # green .. red
    assert "/meshcat/tightest_pair/a" in fake.rec.objects
    assert "targets by deflection" in notes and "tightest pair" in notes and "obstacles" in notes
    assert "targets by deflection" in pages[0]
    # the page's tooltips carry the CSV's figures, target by target
    hover = {label.id: label for label in labels}
    assert set(hover) == {r["id"] for r in table}
    for r in table:
        assert hover[r["id"]].status == r["status"]
        if r["deflection_um"]:
            assert hover[r["id"]].deflection_um == pytest.approx(float(r["deflection_um"]))
        if r["min_clearance_mm"]:
            assert hover[r["id"]].clearance_mm == pytest.approx(float(r["min_clearance_mm"]))


def test_a_program_view_draws_the_panel_over_every_target() -> None:
    """Without a surface given, the panel is the plane through the targets square to their
    measured normals, centred on them and reaching past the outermost."""
    import numpy as np

    from drillnormal.program.correct import correct_program
    from drillnormal.program.panel import Panel, grid_program
    from drillnormal.robots import load_cell
    from drillnormal.surfaces import Plane
    from drillnormal.viz.program import PANEL_MARGIN, _program_panel

    robot = load_cell("ur10")
    panel = Panel(
        np.array([0.65, 0.15, 0.35]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), 1e3
    )
    program = grid_program(panel, 3, 4, 0.05)
    h = robot.head.readings(Plane(np.zeros((12, 3)), np.tile([0.0, 0.0, -1.0], (12, 1))))
    run = correct_program(robot, robot.head, program, h)
    found = _program_panel(run, None)
    assert found is not None
    surface, centre, normal, half = found
    np.testing.assert_allclose(centre, program.xyz.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(normal, [0.0, 0.0, 1.0], atol=1e-9)  # the panel's outward normal
    reach = np.linalg.norm(program.xyz - centre, axis=1).max()
    assert half == pytest.approx(reach + PANEL_MARGIN)
    assert isinstance(surface, Plane)
