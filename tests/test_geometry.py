"""Geometry of the generated URDF (visual and collision primitives sized from the subject), the
GeometryModels of ArmModel, and the clearance of the prosthesis from the body, checked against
coal's own distance, analytic gaps and contact poses built for the purpose."""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from scipy.optimize import brentq

from tests.conftest import DATA
from toolkit.arm.loading import example_robot_data_dir, load_urdf_geometry
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.arm.urdf import GEOMETRY_RATIOS, build_urdf
from toolkit.errors import ModelError
from toolkit.recordings.subject_files import read_subject

ROBOTS = example_robot_data_dir() / "example-robot-data" / "robots"
HUMAN_RGBA = (79 / 255, 124 / 255, 192 / 255)
PROSTHESIS_RGBA = (1.0, 127 / 255, 14 / 255)


@pytest.fixture(scope="module")
def arm():
    return ArmModel.from_subject(DEFAULT_SUBJECT)


def bodies_with_mass(text: str) -> list[str]:
    return [link.get("name") for link in ET.fromstring(text).findall("link") if link.find("inertial") is not None]


@pytest.mark.parametrize("subject,prosthesis", [
    (DEFAULT_SUBJECT, Prosthesis()),
    (Subject.from_height(1.62, sex="female", side="left"), Prosthesis(wrist=True)),
])
def test_every_body_has_visual_and_collision_geometry_in_pinocchio_and_yourdfpy(subject, prosthesis):
    text = build_urdf(subject, prosthesis)
    model = pin.buildModelFromXML(text)
    for kind in (pin.VISUAL, pin.COLLISION):
        geom = pin.buildGeomFromUrdfString(model, text, kind)
        carriers = {model.frames[o.parentFrame].name for o in geom.geometryObjects}
        assert set(bodies_with_mass(text)) <= carriers
        assert {"pelvis", "head", "sound_arm"} <= carriers  # legs, head, the other arm
    robot = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    for name in bodies_with_mass(text):
        assert robot.link_map[name].visuals and robot.link_map[name].collisions


def test_materials_tell_the_prosthesis_from_the_human(arm):
    for obj in arm.visual_model.geometryObjects:
        link = arm.model.frames[obj.parentFrame].name
        expected = PROSTHESIS_RGBA if link in ("forearm", "prosthetic_hand") else HUMAN_RGBA
        np.testing.assert_allclose(obj.meshColor[:3], expected, atol=1e-6, err_msg=obj.name)


def test_segment_widths_come_from_user_info_else_from_height():
    s1 = read_subject(DATA / "vrproep" / "Raw" / "S1" / "userInfo.json")
    assert s1.upper_arm_width == pytest.approx(0.07) and s1.forearm_width == pytest.approx(0.08)
    geom = {o.name: o.geometry for o in ArmModel.from_subject(s1).collision_model.geometryObjects}
    assert geom["upper_arm_0"].radius == pytest.approx(0.035) and geom["forearm_0"].radius == pytest.approx(0.04)
    assert 2 * geom["forearm_0"].halfLength == pytest.approx(s1.forearm_length)
    assert 2 * geom["upper_arm_0"].halfLength == pytest.approx(s1.upper_arm_length)
    plain = Subject.from_height(1.8)
    geom = {o.name: o.geometry for o in ArmModel.from_subject(plain).collision_model.geometryObjects}
    assert geom["forearm_0"].radius == pytest.approx(0.5 * GEOMETRY_RATIOS["forearm_diameter"] * 1.8)
    # The trunk's stadium: a box between two cylinders whose diameter is the chest depth.
    assert 2 * geom["trunk_1"].radius == pytest.approx(GEOMETRY_RATIOS["chest_depth"] * 1.8)
    assert 2 * geom["trunk_0"].halfSide[0] == pytest.approx(GEOMETRY_RATIOS["chest_depth"] * 1.8)
    assert 2 * geom["trunk_0"].halfSide[2] + 2 * geom["trunk_1"].radius == pytest.approx(
        GEOMETRY_RATIOS["chest_breadth"] * 1.8)



def test_widths_round_trip_through_user_info(tmp_path):
    import json

    s = Subject(1.7, 0.28, 0.25, 0.18, name="w", upper_arm_width=0.09, forearm_width=0.07)
    path = tmp_path / "userInfo.json"
    path.write_text(json.dumps(s.to_vrproep()))
    assert Subject.from_vrproep(path) == s


def test_left_model_is_the_mirror_of_the_right_one():
    right = ArmModel.from_subject(Subject.from_height(1.7))
    left = ArmModel.from_subject(Subject.from_height(1.7, side="left"))
    q = right.random_q(np.random.default_rng(2))
    mirror = np.diag([1.0, 1.0, -1.0])
    a, b = right, left
    ga, gb = pin.GeometryData(a.visual_model), pin.GeometryData(b.visual_model)
    pin.forwardKinematics(a.model, a.data, q)
    pin.updateGeometryPlacements(a.model, a.data, a.visual_model, ga)
    pin.forwardKinematics(b.model, b.data, q)
    pin.updateGeometryPlacements(b.model, b.data, b.visual_model, gb)
    for k in range(a.visual_model.ngeoms):
        np.testing.assert_allclose(gb.oMg[k].translation, mirror @ ga.oMg[k].translation, atol=1e-12)


# --- clearance ----------------------------------------------------------------------------------

def coal_min_distance(arm: ArmModel, q) -> tuple[float, tuple[str, str]]:
    """Smallest distance over the prosthetic x body pairs by coal.distance directly (shapes and
    placements rebuilt here, not through Pinocchio's computeDistances)."""
    geom = arm.collision_model
    prosthetic, others = arm.clearance_bodies(geom)
    data, gdata = arm.model.createData(), pin.GeometryData(geom)
    pin.forwardKinematics(arm.model, data, q)
    pin.updateGeometryPlacements(arm.model, data, geom, gdata)
    best = (math.inf, ("", ""))
    for a in prosthetic:
        for b in others:
            ta, tb = gdata.oMg[a], gdata.oMg[b]
            res = coal.DistanceResult()
            d = coal.distance(geom.geometryObjects[a].geometry, coal.Transform3s(ta.rotation, ta.translation),
                              geom.geometryObjects[b].geometry, coal.Transform3s(tb.rotation, tb.translation),
                              coal.DistanceRequest(), res)
            if d < best[0]:
                best = (d, (geom.geometryObjects[a].name, geom.geometryObjects[b].name))
    return best


def test_clearance_pairs_the_prosthesis_with_the_rest_of_the_body_but_not_the_residual_limb(arm):
    prosthetic, others = arm.clearance_bodies()
    names = lambda ids: {arm.collision_model.geometryObjects[k].name for k in ids}  # noqa: E731
    assert names(prosthetic) == {"forearm_0", "prosthetic_hand_0"}
    assert "upper_arm_0" not in names(others)
    assert {"trunk_0", "trunk_1", "trunk_2", "head_1", "pelvis_0", "pelvis_1", "pelvis_2", "sound_arm_0",
            "sound_arm_2"} <= names(others)


def test_clearance_equals_coals_own_distance_on_random_poses(arm):
    rng = np.random.default_rng(11)
    for _ in range(25):
        q = arm.random_q(rng)
        c = arm.clearance(q)
        d, pair = coal_min_distance(arm, q)
        assert c.distance == pytest.approx(d, abs=1e-6)
        assert c.pair == pair or abs(c.distance - d) < 1e-9


def test_hanging_arm_gap_is_shoulder_width_minus_pelvis_and_forearm():
    s = DEFAULT_SUBJECT
    arm = ArmModel.from_subject(s)
    c = arm.clearance(np.zeros(arm.nq))  # everything straight down: forearm beside the pelvis
    shoulder_z = arm.frame_position(np.zeros(arm.nq), "shoulder")[2]
    g = {k: v * s.height for k, v in GEOMETRY_RATIOS.items()}
    gap = shoulder_z - 0.5 * g["hip_breadth"] - 0.5 * g["forearm_diameter"]
    assert c.pair == ("forearm_0", "pelvis_0")
    assert c.distance == pytest.approx(gap, abs=1e-6)
    assert gap > 0.005


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (K, 2)."""
    for poly in (a, b):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _rect_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Signed distance between two convex polygons (K, 2): the vertex-edge minimum when apart, -1
    when they overlap (only its sign is used then)."""
    if _overlap(a, b):
        return -1.0
    return min(_segment_distance(p, poly[i], poly[(i + 1) % len(poly)])
               for src, poly in ((a, b), (b, a)) for p in src for i in range(len(poly)))


def _segment_distance(p, u, v) -> float:
    t = np.clip((p - u) @ (v - u) / ((v - u) @ (v - u)), 0.0, 1.0)
    return float(np.linalg.norm(p - (u + t * (v - u))))


def _disc_distance(poly: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Signed distance between a convex polygon (K, 2) and a disc: -1 when they overlap."""
    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    sides = [cross(poly[(i + 1) % len(poly)] - poly[i], centre - poly[i]) for i in range(len(poly))]
    inside = all(x >= 0 for x in sides) or all(x <= 0 for x in sides)
    d = -1.0 if inside else min(_segment_distance(centre, poly[i], poly[(i + 1) % len(poly)])
                                 for i in range(len(poly))) - radius
    return -1.0 if d < 0 else d


def test_forearm_swung_onto_the_chest_touches_it_where_the_plane_geometry_says():
    """Upper arm hanging, elbow at 90 deg (forearm horizontal, forward), the upper arm turned
    inwards about the vertical by theta: the forearm sweeps towards the trunk's front. The trunk is
    a vertical prism whose cross-section is a stadium (a rectangle between two discs) and the
    forearm a horizontal cylinder, so their distance is the 2-D distance between the stadium and
    the forearm's outline seen from above: the smallest over the rectangle and the two discs."""
    s = DEFAULT_SUBJECT
    arm = ArmModel.from_subject(s)
    geom = {o.name: o for o in arm.collision_model.geometryObjects}
    r_f = geom["forearm_0"].geometry.radius
    data, gdata = arm.model.createData(), pin.GeometryData(arm.collision_model)
    trunk = ("trunk_0", "trunk_1", "trunk_2")

    def pose(theta):
        q = np.zeros(arm.nq)
        q[arm.idx_q("elbow_flexion")] = np.pi / 2
        q[arm.idx_q("shoulder_rotation")] = theta
        return q

    def plane_distances(theta):
        q = pose(theta)
        pin.forwardKinematics(arm.model, data, q)
        pin.updateGeometryPlacements(arm.model, data, arm.collision_model, gdata)
        at = {n: gdata.oMg[arm.collision_model.getGeometryId(n)].translation[[0, 2]] for n in trunk}
        hx, _, hz = geom["trunk_0"].geometry.halfSide
        box = np.array([[at["trunk_0"][0] + sx * hx, at["trunk_0"][1] + sz * hz]
                        for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        e = arm.frame_position(q, "elbow")
        w = arm.frame_position(q, "prosthetic_hand")  # wrist
        assert abs(e[1] - w[1]) < 1e-12  # horizontal forearm
        u = (w - e)[[0, 2]] / np.linalg.norm((w - e)[[0, 2]])
        n = np.array([-u[1], u[0]]) * r_f
        e2, w2 = e[[0, 2]], w[[0, 2]]
        outline = np.array([e2 + n, w2 + n, w2 - n, e2 - n])
        return {"trunk_0": _rect_distance(outline, box),
                **{k: _disc_distance(outline, at[k], geom[k].geometry.radius) for k in trunk[1:]}}

    def plane_distance(theta):
        return min(plane_distances(theta).values())

    assert plane_distance(0.0) > 0.01 and plane_distance(1.2) < 0  # apart, then across the chest
    theta_touch = brentq(plane_distance, 0.0, 1.2, xtol=1e-12)
    touched = min(plane_distances(theta_touch), key=plane_distances(theta_touch).get)
    c = arm.clearance(pose(theta_touch))
    assert c.pair == ("forearm_0", touched)
    assert abs(c.distance) < 1e-3
    for theta in (0.5 * theta_touch, 0.8 * theta_touch):  # apart: the same distance as in the plane
        assert arm.clearance(pose(theta)).distance == pytest.approx(plane_distance(theta), abs=1e-6)
    deeper = arm.clearance(pose(theta_touch + 0.1))
    assert deeper.distance < -0.005 and deeper.pair[0] == "forearm_0" and deeper.pair[1] in trunk
    assert not deeper.hand_enters_body  # the forearm is in the chest, the hand still outside


def test_min_clearance_over_a_trajectory_equals_the_smallest_sample(arm):
    rng = np.random.default_rng(5)
    q0, q1 = arm.random_q(rng), arm.random_q(rng)
    s = np.linspace(0.0, 1.0, 120)[:, None]
    q = q0 + s * (q1 - q0)
    every = [arm.clearance(qk) for qk in q]
    i, c = arm.min_clearance(q)
    k = int(np.argmin([x.distance for x in every]))
    assert c.distance == pytest.approx(every[k].distance, abs=1e-9)
    assert every[i].distance == pytest.approx(c.distance, abs=1e-9)
    assert c.hand_distance == pytest.approx(min(x.hand_distance for x in every), abs=1e-9)


@pytest.mark.parametrize("modality", ["TS", "JS", "EP"])
def test_min_clearance_of_a_simulated_reach_is_the_smallest_of_every_sample(modality):
    """Most pairs are skipped at most samples (a trunk motion leaves a forearm-trunk distance
    unchanged, and counts for nothing in that pair's bound): the index, pair and distances must
    still be those of the sample-by-sample minimum."""
    from planners.experiment import simulate_reach

    model, motion = simulate_reach(DEFAULT_SUBJECT, modality, "far", seed=3)
    every = [model.clearance(qk) for qk in motion.q]
    k = int(np.argmin([c.distance for c in every]))
    i, c = model.min_clearance(motion.q)
    assert i == k and c.pair == every[k].pair and c.distance == every[k].distance
    assert np.array_equal(c.point_prosthetic, every[k].point_prosthetic)
    assert c.hand_distance == min(x.hand_distance for x in every)


def test_simulated_trials_report_min_clearance_and_whether_the_hand_entered_the_body():
    from planners.experiment import simulate_reach
    from planners.log_frame import CLEARANCE_COLUMNS, motion_to_trial

    model, motion = simulate_reach(DEFAULT_SUBJECT, "TS", "far")
    _, c = model.min_clearance(motion.q)
    assert motion.info["min_clearance"] == pytest.approx(c.distance, abs=1e-6)  # EPA depth: ~1e-7
    assert motion.info["hand_enters_body"] is (c.hand_distance < 0)
    trial = motion_to_trial(model, motion)
    for col in CLEARANCE_COLUMNS:
        assert np.all(trial.extra[col] == float(motion.info[col]))


# --- models from elsewhere ------------------------------------------------------------------------

def test_human_description_meshes_load_and_its_clearance_uses_them():
    model, visual = load_urdf_geometry(ROBOTS / "human_description" / "robots" / "human.urdf")
    assert visual.ngeoms > 15 and all(o.meshPath.lower().endswith(".stl") for o in visual.geometryObjects)
    from toolkit.arm.human_description import human_description_arm

    arm = human_description_arm()
    c = arm.clearance(arm.neutral())
    assert c.prosthetic.startswith("left_") and 0.0 < c.distance < 0.1


def test_a_missing_mesh_names_the_file_and_the_link(tmp_path):
    text = (ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf").read_text()
    bad = tmp_path / "ur5.urdf"
    bad.write_text(text.replace("ur5/visual/forearm.dae", "ur5/visual/forarm.dae"))
    with pytest.raises(ModelError, match=r"link 'forearm_link' visual mesh '.*forarm\.dae' not found"):
        load_urdf_geometry(bad)
    with pytest.raises(ModelError, match="not a folder"):
        load_urdf_geometry(ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf", package_dirs=[tmp_path / "no"])


def test_counterfactual_rows_carry_the_clearance_of_the_replayed_motion():
    from toolkit.recordings.counterfactual import ROW_COLUMNS, counterfactual
    from toolkit.recordings.reconstruct import reconstruct
    from toolkit.recordings.vrproep import read_trial

    s1 = DATA / "vrproep" / "Raw" / "S1"
    rec = reconstruct(read_trial(s1 / "Data" / "Jac" / "Motion" / "session_3" / "i_1.csv"),
                      read_subject(s1 / "userInfo.json"))
    cf = counterfactual(rec, ["general"])
    assert {"min_clearance_m", "hand_enters_body"} <= set(ROW_COLUMNS)
    twin = ArmModel.from_subject(rec.model.subject, rec.model.prosthesis)
    cols = [rec.model.joint_names.index(n) for n in twin.joint_names]
    for (_, name), path in cf.paths.items():
        row = {**path.metrics()}
        if name == "recorded":  # the reconstructed arm with the logged elbow, on the subject's own model
            _, c = twin.min_clearance(rec.q[path.start:path.stop][:, cols])
            assert row["min_clearance_m"] == pytest.approx(c.distance, abs=1e-6)
            assert row["hand_enters_body"] == float(c.hand_enters_body)
        assert np.isfinite(row["min_clearance_m"])
