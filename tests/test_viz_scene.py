"""meshcat preview export: the page is self-contained, and the scene it replays shows the model's
own kinematics (checked against Pinocchio directly and the subject's measurements)."""

from __future__ import annotations

import base64
import re

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import DATA
from toolkit.arm.loading import example_robot_data_dir, load_urdf_geometry
from toolkit.arm.model import ArmModel
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.arm.urdf import build_urdf
from toolkit.cli import main
from toolkit.errors import OutputExistsError, SynergyInputError
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial
from toolkit.viz import meshcat_commands, scene, skeleton

S1 = DATA / "vrproep" / "Raw" / "S1"
TS_TRIAL = S1 / "Data" / "Jac" / "Motion" / "session_3" / "i_1.csv"
# Standing frame (x fwd, y up, z right) -> meshcat (z up), written out independently.
TO_DISPLAY = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def reach(model: ArmModel, n: int = 91, dt: float = 1 / 90):
    """Shoulder flexion up, elbow extension and a little trunk flexion over (n - 1) dt seconds."""
    t = np.arange(n) * dt
    s = t / t[-1]
    q = np.tile(model.neutral(), (n, 1))
    j = {name: k for k, name in enumerate(model.joint_names)}
    q[:, j["shoulder_flexion"]] = np.radians(10 + 70 * s)
    q[:, j["elbow_flexion"]] = np.radians(90 - 75 * s)
    q[:, j["trunk_flexion"]] = np.radians(12 * s)
    return t, q


def commands(page: str) -> list[dict]:
    """The meshcat command messages embedded in an exported page."""
    block = re.search(r"var commands = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'"([A-Za-z0-9+/=]+)"', block)]


def objects(cmds) -> dict[str, dict]:
    return {c["path"]: c["object"] for c in cmds if c["type"] == "set_object"}


def clips(cmds) -> dict[str, dict[str, list]]:
    anim = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anim) == 1
    out = {}
    for a in anim[0]["animations"]:
        out[a["path"]] = {tr["name"]: tr["keys"] for tr in a["clip"]["tracks"]}
    return out


@pytest.fixture(scope="module")
def model():
    return ArmModel.from_subject(DEFAULT_SUBJECT)


@pytest.fixture(scope="module")
def simulated_page(model):
    t, q = reach(model)
    return t, q, scene.preview_html(model, (t, q), targets={"far": [0.7, 1.2, 0.2]}, aim_index=30)


def test_page_loads_nothing_from_the_network(simulated_page):
    page = simulated_page[2]
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)\s*=", page, re.I)
    assert not re.search(r"url\(\s*['\"]?(https?:)?//", page, re.I)
    assert not re.search(r"@import", page)
    # The only absolute URLs left: XML namespace names inside three.js (never fetched) and the
    # websocket template of meshcat's Viewer.connect(), which the page never calls.
    urls = set(re.findall(r"(?:https?|wss?)://[^\s\"'<>)]+", page))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg", "ws://${location.host}`"}, urls
    assert "viewer.connect(" not in page


def test_page_is_deterministic_and_embeds_no_host_identity(model, simulated_page):
    t, q, page = simulated_page
    again = scene.preview_html(model, (t, q), targets={"far": [0.7, 1.2, 0.2]}, aim_index=30)
    assert again == page
    ids = {o["object"]["uuid"] for o in objects(commands(page)).values()}
    assert all(int(i.split("-")[2][0], 16) == 5 for i in ids)  # name-based uuid5, not uuid1 (MAC, time)


def test_animation_plays_at_the_trajectory_times(simulated_page):
    t, _, page = simulated_page
    hand = clips(commands(page))["/meshcat/preview/markers/hand_point"]
    times = np.array([k["time"] for k in hand[".position"]])
    np.testing.assert_allclose(times, t - t[0], atol=1e-12)
    anim = [c for c in commands(page) if c["type"] == "set_animation"][0]
    assert all(a["clip"]["fps"] == 1 for a in anim["animations"])  # key times are seconds


def test_hand_marker_follows_pinocchio_forward_kinematics(simulated_page):
    t, q, page = simulated_page
    pm = pin.buildModelFromXML(build_urdf(DEFAULT_SUBJECT))
    pd = pm.createData()
    fid = pm.getFrameId("hand")
    hand = []
    for qk in q:
        pin.framesForwardKinematics(pm, pd, qk)
        hand.append(pd.oMf[fid].translation.copy())
    hand = np.array(hand)
    keys = clips(commands(page))["/meshcat/preview/markers/hand_point"][".position"]
    shown = np.array([k["value"] for k in keys])
    # Same motion up to the scene's centring offset, in z-up display axes.
    np.testing.assert_allclose(shown - shown[0], (hand - hand[0]) @ TO_DISPLAY.T, atol=2e-6)


def body_matrices(cmds, name: str) -> np.ndarray:
    """World placements (N, 4, 4) of a model body as the page animates it (display frame)."""
    keys = clips(cmds)[f"/meshcat/preview/model/{name}"]
    pos = np.array([k["value"] for k in keys[".position"]])
    quat = np.array([k["value"] for k in keys[".quaternion"]])
    out = np.tile(np.eye(4), (pos.shape[0], 1, 1))
    out[:, :3, :3] = [pin.Quaternion(w, x, y, z).toRotationMatrix() for x, y, z, w in quat]
    out[:, :3, 3] = pos
    return out


def test_model_geometry_is_drawn_at_pinocchio_placements_in_its_materials(simulated_page):
    t, q, page = simulated_page
    cmds = commands(page)
    obj = objects(cmds)
    pm = pin.buildModelFromXML(build_urdf(DEFAULT_SUBJECT))
    vm = pin.buildGeomFromUrdfString(pm, build_urdf(DEFAULT_SUBJECT), pin.VISUAL)
    assert {f"/meshcat/preview/model/{o.name}" for o in vm.geometryObjects} <= set(obj)
    pd, gd = pm.createData(), pin.GeometryData(vm)
    fore = vm.getGeometryId("forearm_0")
    expected = []
    for qk in q:
        pin.forwardKinematics(pm, pd, qk)
        pin.updateGeometryPlacements(pm, pd, vm, gd)
        expected.append(gd.oMg[fore].homogeneous)
    expected = np.array(expected)
    shown = body_matrices(cmds, "forearm_0")
    rot = np.eye(4)
    rot[:3, :3] = TO_DISPLAY
    # Rotations match exactly; positions up to the scene's centring offset.
    np.testing.assert_allclose(shown[:, :3, :3], np.einsum("ij,njk->nik", TO_DISPLAY, expected[:, :3, :3]), atol=1e-5)
    moved = expected[:, :3, 3] @ TO_DISPLAY.T
    np.testing.assert_allclose(shown[:, :3, 3] - shown[0, :3, 3], moved - moved[0], atol=2e-6)
    # The forearm is the prosthesis (orange), the upper arm and trunk human (blue).
    color = {p.rsplit("/", 1)[-1]: o["materials"][0]["color"] for p, o in obj.items() if "/model/" in p}
    assert color["forearm_0"] == color["prosthetic_hand_0"] == skeleton.PROSTHESIS_COLOR
    assert color["upper_arm_0"] == color["trunk_0"] == color["head_1"] == skeleton.HUMAN_COLOR
    geo = obj["/meshcat/preview/model/forearm_0"]["geometries"][0]
    s = DEFAULT_SUBJECT
    assert geo["type"] == "CylinderGeometry"
    assert geo["height"] == pytest.approx(s.forearm_length) and geo["radiusTop"] == pytest.approx(0.025 * s.height)


def test_aim_line_appears_at_switch_on_along_shoulder_to_hand(model, simulated_page):
    t, q, page = simulated_page
    aim = clips(commands(page))["/meshcat/preview/segments/aim_line"]
    vis = aim[".visible"]
    assert [k["value"] for k in vis] == [False, True, True]
    assert vis[0]["time"] == 0.0 and vis[1]["time"] == pytest.approx(t[30] - t[0])
    # At switch-on the cylinder (+y of its node) points from the shoulder through the hand.
    x, y, z, w = aim[".quaternion"][30]["value"]
    axis = np.array([2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)])
    d = model.hand_position(q[30]) - model.frame_position(q[30], "shoulder")
    np.testing.assert_allclose(axis, TO_DISPLAY @ d / np.linalg.norm(d), atol=1e-5)
    length = aim[".scale"][30]["value"][1]
    assert length == pytest.approx(2 * np.linalg.norm(d), abs=1e-5)


@settings(max_examples=60, deadline=None)
@given(q_e=st.floats(0.1, 2.4), ang_a=st.floats(0.05, 1.2), yaw=st.floats(-np.pi, np.pi))
def test_elbow_from_qe_recovers_the_triangle(q_e, ang_a, yaw):
    # Build a shoulder(A)-elbow(E)-hand(H) triangle with elbow angle q_e (interior pi - q_e).
    l_l = 0.31
    ang_h = q_e - ang_a  # angles of the triangle sum to pi
    if ang_h <= 0.05:
        return
    rot = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    a = np.array([0.0, 1.4, 0.3])
    d = l_l * np.sin(q_e) / np.sin(ang_a)  # law of sines: |AH| / sin(E) = l_l / sin(A)
    h = a + rot @ np.array([d, 0.0, 0.0])
    e = h + l_l * (rot @ np.array([-np.cos(ang_h), -np.sin(ang_h), 0.0]))
    u = a + 0.8 * (e - a)  # tracker on the upper arm
    got = skeleton._elbow_from_qe(a[None], u[None], h[None], np.array([q_e]), l_l)[0]
    np.testing.assert_allclose(got, e, atol=1e-9)


def test_recorded_trial_elbow_is_l_l_from_hand_at_the_logged_angle():
    subject = read_subject(S1 / "userInfo.json")
    trial = read_trial(TS_TRIAL)
    sk = skeleton.trial_skeleton(trial, subject)
    e, h, a = sk.points["elbow"], sk.points["hand"], sk.points["acromion"]
    np.testing.assert_allclose(np.linalg.norm(h - e, axis=1), subject.l_l, atol=1e-9)
    cos_e = np.sum((a - e) * (h - e), axis=1) / (np.linalg.norm(a - e, axis=1) * np.linalg.norm(h - e, axis=1))
    interior = np.arccos(np.clip(cos_e, -1, 1))
    q_e = -trial.elbow_angle
    solvable = subject.l_l * np.sin(q_e) < np.linalg.norm(h - a, axis=1)
    assert solvable.mean() > 0.9
    np.testing.assert_allclose(interior[solvable], np.pi - q_e[solvable], atol=1e-7)
    # Mirror on x only (the left-handed Unity log): heights equal, the right side stays +z.
    np.testing.assert_allclose(sk.points["hand"][:, 1], trial.hand[:, 1])
    np.testing.assert_allclose(sk.points["hand"][:, 0], -trial.hand[:, 0])
    assert np.all(sk.points["acromion"][:, 2] > sk.points["c7"][:, 2])  # S1 is right-sided


def test_recorded_preview_shows_trackers_and_the_aim_line_from_switch_on(tmp_path):
    subject = read_subject(S1 / "userInfo.json")
    trial = read_trial(TS_TRIAL)
    out = scene.export_preview(subject, trial, tmp_path / "rec.html")
    cmds = commands(out.read_text())
    names = {p.rsplit("/", 1)[-1] for p in objects(cmds)}
    assert {"c7_tracker", "acromion_tracker", "upper_arm_tracker", "elbow_joint", "aim_line", "trace"} <= names
    aim = clips(cmds)["/meshcat/preview/segments/aim_line"][".visible"]
    k_on = int(np.argmax(trial.enable))
    assert [k["value"] for k in aim] == [False, True, True]
    assert aim[1]["time"] == pytest.approx(trial.t[k_on] - trial.t[0])


def test_export_refuses_to_overwrite_without_force(tmp_path, model):
    t, q = reach(model, n=5)
    path = scene.export_preview(model, (t, q), tmp_path / "p.html")
    with pytest.raises(OutputExistsError):
        scene.export_preview(model, (t, q), path)
    assert scene.export_preview(model, (t, q), path, force=True) == path


def test_bad_motion_is_a_toolkit_error(model):
    t, q = reach(model, n=5)
    with pytest.raises(SynergyInputError, match="q: expected shape"):
        scene.preview_html(model, (t, q[:, :3]))
    with pytest.raises(SynergyInputError, match="aim_index"):
        scene.preview_html(model, (t, q), aim_index=5)
    bad = q.copy()
    bad[2, 0] = np.nan
    with pytest.raises(SynergyInputError):
        scene.preview_html(model, (t, bad))
    with pytest.raises(SynergyInputError, match="t: expected"):
        scene.preview_html(model, (t[::-1], q))
    with pytest.raises(SynergyInputError, match="needs an ArmModel"):
        scene.preview_html(DEFAULT_SUBJECT, (t, q))
    with pytest.raises(SynergyInputError, match="targets"):
        scene.preview_html(model, (t, q), targets={"far": [1.0, np.inf, 0.0]})


def test_cli_preview_of_a_trial_uses_its_user_info_and_never_clobbers(tmp_path, capsys):
    out = tmp_path / "trial.html"
    argv = ["preview", "--trial", str(TS_TRIAL), "-o", str(out)]
    assert main(argv) == 0
    assert "subject 'S1' from" in capsys.readouterr().out
    names = {p.rsplit("/", 1)[-1] for p in objects(commands(out.read_text()))}
    assert "elbow_joint" in names  # the subject's l_l was found, so the elbow is drawn
    before = out.read_bytes()
    assert main(argv) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main([*argv, "--force"]) == 0


def simulated_hand_and_target(page: str, target: str):
    cmds = commands(page)
    hand = np.array([k["value"] for k in clips(cmds)["/meshcat/preview/markers/hand_point"][".position"]])
    goal = [c for c in cmds if c["type"] == "set_transform" and c["path"] == f"/meshcat/preview/targets/{target}"]
    return hand, np.array(goal[0]["matrix"]).reshape(4, 4).T[:3, 3]


@pytest.mark.parametrize("modality", ["ab", "ts"])
def test_cli_preview_simulates_a_reach_that_ends_at_the_target(tmp_path, modality):
    out = tmp_path / f"{modality}.html"
    assert main(["preview", "--simulate", "far", "--modality", modality, "--seed", "3", "-o", str(out)]) == 0
    hand, goal = simulated_hand_and_target(out.read_text(), "far")
    assert np.linalg.norm(hand[0] - goal) > 0.2  # starts away from the target...
    assert np.linalg.norm(hand[-1] - goal) < 0.03  # ...and ends there
    cmds = commands(out.read_text())
    color = objects(cmds)["/meshcat/preview/model/forearm_0"]["materials"][0]["color"]
    assert color == (skeleton.HUMAN_COLOR if modality == "ab" else skeleton.PROSTHESIS_COLOR)
    assert ("/meshcat/preview/segments/aim_line" in objects(cmds)) == (modality == "ts")


def test_cli_preview_without_a_subject_for_a_loose_trial_says_what_to_give(tmp_path, capsys):
    loose = tmp_path / "i_1.csv"
    loose.write_bytes(TS_TRIAL.read_bytes())
    out = tmp_path / "x.html"
    assert main(["preview", "--trial", str(loose), "-o", str(out)]) == 2
    assert "cannot identify the trial" in capsys.readouterr().err  # outside the layout: modality unknown
    assert main(["preview", "--trial", str(loose), "--modality", "ts", "-o", str(out)]) == 2
    assert "no userInfo.json in the trial's subject folder" in capsys.readouterr().err
    assert not out.exists()
    assert main(["preview", "--trial", str(loose), "--modality", "ts", "--user", str(S1 / "userInfo.json"),
                 "-o", str(out)]) == 0


@pytest.mark.parametrize("side", ["right", "left"])
def test_camera_looks_from_the_prosthetic_side(side):
    subject = Subject.from_height(1.7, side=side)
    model = ArmModel.from_subject(subject)
    t, q = reach(model, n=10)
    cmds = commands(scene.preview_html(model, (t, q)))
    cam = [c for c in cmds if c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"]
    local = cam[0]["value"]
    display_y = -local[2]  # the camera's parent is rotated +90 deg about x: local z = -display y
    standing_z = -display_y
    shoulder_z = model.frame_position(model.neutral(), "shoulder")[2]
    assert np.sign(standing_z) == np.sign(shoulder_z) == (1 if side == "right" else -1)


# --- any URDF: geometry objects and meshes -------------------------------------------------------

ROBOTS = example_robot_data_dir() / "example-robot-data" / "robots"
UR5 = ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"
HUMAN = ROBOTS / "human_description" / "robots" / "human.urdf"


@pytest.fixture(scope="module")
def ur5_page():
    model, visual = load_urdf_geometry(UR5)
    sk = skeleton.urdf_skeleton(model, visual, up="z", duration=1.0, rate=10.0)
    return model, visual, sk, scene.page_html(meshcat_commands.build_scene(sk), "ur5")


def shown_vertices(obj: dict, name: str) -> np.ndarray:
    geo = obj[f"/meshcat/preview/model/{name}"]["geometries"][0]
    assert geo["type"] == "BufferGeometry"
    return np.frombuffer(geo["data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3)


def test_urdf_preview_draws_every_visual_object_with_its_mesh(ur5_page):
    """Every mesh (UR5: DAE, human: STL with a scale) is drawn as the triangles coal loaded from
    its file, scale applied once (the node then has unit scale)."""
    model, visual, _, page = ur5_page
    model_h, visual_h = load_urdf_geometry(HUMAN)
    page_h = scene.page_html(meshcat_commands.build_scene(
        skeleton.urdf_skeleton(model_h, visual_h, up="y", duration=1.0, rate=5.0)), "h")
    for vis, text, suffix in ((visual, page, ".dae"), (visual_h, page_h, ".stl")):
        cmds = commands(text)
        obj = objects(cmds)
        scales = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T[:3, :3]
                  for c in cmds if c["type"] == "set_transform"}
        for o in vis.geometryObjects:
            assert o.meshPath.lower().endswith(suffix)
            np.testing.assert_allclose(shown_vertices(obj, o.name), np.array(o.geometry.vertices()), atol=1e-6)
            rot = scales[f"/meshcat/preview/model/{o.name}"]
            np.testing.assert_allclose(np.linalg.norm(rot, axis=0), 1.0, atol=1e-6)
    extent = np.ptp(np.array(visual_h.geometryObjects[0].geometry.vertices()), axis=0)
    assert 0.1 < extent.max() < 0.5  # the pelvis mesh, scaled by its URDF <mesh scale> to metres


def test_urdf_preview_places_meshes_by_pinocchio_forward_kinematics(ur5_page):
    model, visual, sk, page = ur5_page
    cmds = commands(page)
    data, gdata = model.createData(), pin.GeometryData(visual)
    name = visual.geometryObjects[visual.ngeoms - 2].name  # a wrist link: moved by five joints
    k = visual.getGeometryId(name)
    expected = []
    for q in sk_q(model, sk):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, visual, gdata)
        expected.append(gdata.oMg[k].homogeneous)
    expected = np.array(expected)
    shown = body_matrices(cmds, name)
    np.testing.assert_allclose(shown[:, :3, :3], expected[:, :3, :3], atol=1e-5)  # z up: no rotation
    np.testing.assert_allclose(shown[:, :3, 3] - shown[0, :3, 3], expected[:, :3, 3] - expected[0, :3, 3], atol=2e-6)
    assert np.ptp(expected[:, :3, 3], axis=0).max() > 0.05  # it really moves


def sk_q(model, sk):
    """The joint sweep the scene was built from (the same function, the same times)."""
    return skeleton._sweep(model, sk.t[-1] - sk.t[0], 1.0 / float(sk.t[1] - sk.t[0]))[1]


def test_cli_preview_of_a_urdf_and_a_missing_mesh(tmp_path, capsys):
    out = tmp_path / "ur5.html"
    assert main(["preview", "--urdf", str(UR5), "--duration", "1", "-o", str(out)]) == 0
    assert "7 visual objects" in capsys.readouterr().out
    bad = tmp_path / "bad.urdf"
    bad.write_text(UR5.read_text().replace("ur5/visual/base.dae", "ur5/visual/gone.dae"))
    assert main(["preview", "--urdf", str(bad), "-o", str(tmp_path / "bad.html")]) == 2
    err = capsys.readouterr().err
    assert "gone.dae" in err and "base_link" in err and "Traceback" not in err
    assert not (tmp_path / "bad.html").exists()
