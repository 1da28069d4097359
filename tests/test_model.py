
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.arm.human_description import human_description_arm
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import ModelError, SynergyInputError

MODEL = ArmModel.from_subject(DEFAULT_SUBJECT, Prosthesis(wrist=True))


def configs(model):
    return st.lists(st.floats(0.0, 1.0), min_size=model.nq, max_size=model.nq).map(
        lambda u: model.lower + np.array(u) * (model.upper - model.lower))


@settings(max_examples=200, deadline=None)
@given(q=configs(MODEL))
def test_shoulder_to_hand_distance_depends_only_on_the_elbow(q):
    s = DEFAULT_SUBJECT
    q_e = q[MODEL.idx_q("elbow_flexion")[0]]
    d = np.linalg.norm(MODEL.frame_position(q, "hand") - MODEL.frame_position(q, "shoulder"))
    assert abs(d - np.sqrt(s.l_u**2 + s.l_l**2 + 2 * s.l_u * s.l_l * np.cos(q_e))) < 1e-12


def _fd_jacobian(model, q, position, eps=1e-6):
    cols = []
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = eps
        plus, minus = pin.integrate(model.model, q, dv), pin.integrate(model.model, q, -dv)
        cols.append((position(plus) - position(minus)) / (2 * eps))
    return np.array(cols).T


@pytest.mark.parametrize("frame", ["hand", "elbow"])
def test_world_jacobian_matches_finite_differences(frame):
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = MODEL.random_q(rng)
        fd = _fd_jacobian(MODEL, q, lambda x: MODEL.frame_position(x, frame))
        np.testing.assert_allclose(MODEL.frame_jacobian(q, frame, "world")[:3], fd, atol=1e-8)


def test_shoulder_jacobian_is_relative_to_the_trunk_and_matches_finite_differences():
    rng = np.random.default_rng(8)
    trunk = MODEL.idx_q("trunk")
    for _ in range(10):
        q = MODEL.random_q(rng)
        j = MODEL.frame_jacobian(q, "hand", "shoulder")
        fd = _fd_jacobian(MODEL, q, lambda x: MODEL.position_in_reference(x, "hand"))
        np.testing.assert_allclose(j[:3], fd, atol=1e-8)
        np.testing.assert_allclose(j[:, trunk], 0.0, atol=1e-12)


def test_local_jacobian_rotates_to_world():
    q = MODEL.random_q(np.random.default_rng(9))
    rot = MODEL.frame_placement(q, "hand").rotation
    np.testing.assert_allclose(rot @ MODEL.frame_jacobian(q, "hand", "local")[:3],
                               MODEL.frame_jacobian(q, "hand", "world")[:3], atol=1e-12)


def test_neutral_is_within_limits_and_zero_where_allowed():
    q = MODEL.neutral()
    assert MODEL.within_limits(q)
    e = MODEL.idx_q("elbow_flexion")[0]
    assert q[e] == MODEL.lower[e]
    assert np.count_nonzero(q) == 1


def test_groups_and_frames():
    assert MODEL.groups == {
        "trunk": ["trunk_flexion", "trunk_lateral_bend", "trunk_rotation"],
        "girdle": ["girdle_protraction", "girdle_elevation"],
        "shoulder": ["shoulder_rotation", "shoulder_abduction", "shoulder_flexion"],
        "prosthesis": ["elbow_flexion", "wrist_rotation"],
    }
    np.testing.assert_array_equal(MODEL.idx_q("prosthesis"), [8, 9])
    for frame in ("shoulder", "elbow", "hand", "c7", "acromion"):
        MODEL.frame_id(frame)


@pytest.mark.parametrize("q", [np.zeros(3), np.full(10, np.nan), [0, 0, 0, 0, 0, 0, 0, 0, np.inf, 0]])
def test_bad_configuration_is_a_toolkit_error(q):
    with pytest.raises(SynergyInputError, match="q:"):
        MODEL.hand_position(q)


def test_unknown_names_are_model_errors(tmp_path):
    with pytest.raises(ModelError, match="'knee'"):
        MODEL.frame_position(MODEL.neutral(), "knee")
    with pytest.raises(ModelError, match="reference"):
        MODEL.frame_jacobian(MODEL.neutral(), "hand", "body")
    with pytest.raises(ModelError, match="'elbow_pitch'"):
        MODEL.idx_q(["elbow_pitch"])
    path = tmp_path / "arm.urdf"
    path.write_text(MODEL.urdf)
    with pytest.raises(ModelError, match="groups\\['prosthesis'\\]: joint 'elbow'"):
        ArmModel.from_urdf(path, groups={"shoulder": ["shoulder_flexion"], "prosthesis": ["elbow"]})
    with pytest.raises(ModelError, match="'palm'"):
        ArmModel.from_urdf(path, frames={"hand": "palm"})
    with pytest.raises(ModelError, match="cannot read"):
        ArmModel.from_urdf(tmp_path / "missing.urdf")


def test_from_urdf_roundtrip_equals_from_subject(tmp_path):
    s = Subject.from_height(1.6, side="left")
    direct = ArmModel.from_subject(s)
    path = tmp_path / "arm.urdf"
    path.write_text(direct.urdf)
    loaded = ArmModel.from_urdf(path)
    assert loaded.groups == direct.groups
    q = direct.random_q(np.random.default_rng(3))
    np.testing.assert_allclose(loaded.hand_position(q), direct.hand_position(q), atol=1e-15)


def test_example_robot_data_human_loads_with_explicit_groups():
    m = human_description_arm(trunk=("middle_lumbar_Z", "middle_lumbar_X"))
    q = m.random_q(np.random.default_rng(4))
    j = m.frame_jacobian(q, "hand", "shoulder")
    np.testing.assert_allclose(j[:, m.idx_q("trunk")], 0.0, atol=1e-12)
    fd = _fd_jacobian(m, q, lambda x: m.position_in_reference(x, "hand"))
    np.testing.assert_allclose(j[:3], fd, atol=1e-8)


def test_supporting_joints_are_the_chain_to_the_frame():
    names = [MODEL.joint_names[i] for i in MODEL.supporting_joints("hand")]
    assert names == MODEL.joint_names  # the hand sits on the wrist rotator, the last joint
    # {R} hangs on the girdle: the trunk and the girdle move it
    assert [MODEL.joint_names[i] for i in MODEL.supporting_joints("shoulder")] == [*MODEL.groups["trunk"],
                                                                                    *MODEL.groups["girdle"]]
    elbow_only = ArmModel.from_subject(DEFAULT_SUBJECT)
    assert [elbow_only.joint_names[i] for i in elbow_only.supporting_joints("hand")] == elbow_only.joint_names


@pytest.mark.parametrize("arm", [MODEL, human_description_arm()], ids=["toolkit-wrist", "human"])
def test_one_pass_readers_equal_fresh_pinocchio_calls(arm):
    """After one update(q), every reader equals Pinocchio computed from scratch on its own Data."""
    data = arm.model.createData()
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = arm.random_q(rng)
        arm.update(q)
        pin.framesForwardKinematics(arm.model, data, q)
        for frame in ("shoulder", "elbow", "hand"):
            fid = arm.frame_id(frame)
            np.testing.assert_allclose(arm.position(frame), data.oMf[fid].translation, atol=1e-14)
            np.testing.assert_allclose(arm.rotation(fid), data.oMf[fid].rotation, atol=1e-14)
            for ref, kind in (("world", pin.LOCAL_WORLD_ALIGNED), ("local", pin.LOCAL)):
                np.testing.assert_allclose(arm.jacobian(frame, ref),
                                           pin.computeFrameJacobian(arm.model, data, q, fid, kind), atol=1e-13)
        rel = _fd_jacobian(arm, q, lambda x: arm.position_in_reference(x, "hand"))
        arm.update(q)
        np.testing.assert_allclose(arm.jacobian("hand", "shoulder")[:3], rel, atol=1e-7)
        np.testing.assert_allclose(arm.reference_position("hand"), arm.position_in_reference(q, "hand"), atol=1e-15)
        arm.update(q)
        for i in range(arm.nq):
            jid = arm.model.joints[[j.idx_q for j in arm.model.joints].index(i)].id
            np.testing.assert_allclose(arm.axis(i), data.oMi[jid].rotation @ arm.axis_local[i], atol=1e-14)


@pytest.mark.parametrize(("arm", "frame"), [(MODEL, "elbow"), (human_description_arm(), "hand")],
                         ids=["toolkit-wrist", "human"])
def test_jacobian_pass_equals_the_full_pass_for_its_frames(arm, frame):
    """jacobian_pass(frame, (shoulder,)): the frame's Jacobian, its and {R}'s placements of a full
    pass; a frame off the chain is left at the last update, and the readers refuse it until the next."""
    run = arm.jacobian_pass(frame, ("shoulder",))
    fid = arm.frame_id(frame)
    data = arm.model.createData()
    rng = np.random.default_rng(9)
    chain = arm.model.supports[arm.model.frames[fid].parentJoint]
    off_chain = next(f.name for f in arm.model.frames if f.parentJoint not in chain)
    for _ in range(10):
        q0, q = arm.random_q(rng), arm.random_q(rng)
        arm.update(q0)
        kept = arm.position(off_chain).copy()
        j = run(q)
        pin.framesForwardKinematics(arm.model, data, q)
        np.testing.assert_array_equal(j, pin.computeFrameJacobian(arm.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED))
        np.testing.assert_array_equal(arm.jacobian_pass(frame)(q), j)
        arm.update(q)
        np.testing.assert_allclose(j, arm.jacobian(frame), atol=1e-14)
        run(q)
        for f in ("shoulder", frame):
            np.testing.assert_allclose(arm.position(f), data.oMf[arm.frame_id(f)].translation, atol=1e-14)
            np.testing.assert_allclose(arm.rotation(f), data.oMf[arm.frame_id(f)].rotation, atol=1e-14)
        arm.update(q0)
        run(q)
        np.testing.assert_array_equal(arm.data.oMf[arm.frame_id(off_chain)].translation, kept)
        with pytest.raises(ModelError, match=f"frame {off_chain!r}: not computed by the last pass .* call update"):
            arm.position(off_chain)
        for read in (lambda: arm.rotation(off_chain), lambda: arm.axis(0), lambda: arm.jacobian(frame)):
            with pytest.raises(ModelError, match="call update"):
                read()
    with pytest.raises(ModelError, match=f"frame {off_chain!r} is not on the kinematic chain of frame"):
        arm.jacobian_pass(frame, ("shoulder", off_chain))
    with pytest.raises(ModelError, match="'nose'"):
        arm.jacobian_pass("nose")


@pytest.mark.parametrize(("arm", "frame"), [(MODEL, "hand"), (MODEL, "elbow"), (human_description_arm(), "hand")],
                         ids=["toolkit-wrist-hand", "toolkit-wrist-elbow", "human"])
def test_relative_pass_is_the_shoulder_jacobian_of_the_chain_and_leaves_the_model_alone(arm, frame):
    """relative_pass(frame): the columns idx of frame_jacobian(reference="shoulder") (the others are
    zero), the frame's placement in {R}, from its own data: the model's pass is not touched."""
    rel = arm.relative_pass(frame)
    others = np.setdiff1d(np.arange(arm.nv), rel.idx)
    np.testing.assert_array_equal(np.arange(arm.nq)[rel.columns], rel.idx)
    rng = np.random.default_rng(11)
    q0 = arm.random_q(rng)
    arm.update(q0)
    kept = arm.data.oMf[arm.frame_id(frame)].translation.copy()
    for _ in range(20):
        q = arm.random_q(rng)
        j = rel.run(q[rel.idx])
        np.testing.assert_array_equal(arm.data.oMf[arm.frame_id(frame)].translation, kept)
        ref = arm.frame_jacobian(q, frame, reference="shoulder")
        np.testing.assert_allclose(j, ref[:, rel.idx], atol=1e-14)
        np.testing.assert_allclose(ref[:, others], 0.0, atol=1e-14)
        np.testing.assert_allclose(rel.position, arm.reference_position(frame), atol=1e-14)
        np.testing.assert_allclose(rel.rotation, arm.rotation("shoulder").T @ arm.rotation(frame), atol=1e-14)
        arm.update(q0)
    with pytest.raises(ValueError):
        rel.position[0] = 1.0
    with pytest.raises(ModelError, match="is not on the kinematic chain of frame"):
        arm.relative_pass("shoulder", frame)


def test_readers_are_read_only_views_of_the_last_pass():
    q1, q2 = MODEL.neutral(), MODEL.random_q(np.random.default_rng(2))
    MODEL.update(q1)
    hand = MODEL.position("hand")
    with pytest.raises(ValueError):
        hand[0] = 1.0
    kept = hand.copy()
    MODEL.update(q2)
    np.testing.assert_array_equal(hand, MODEL.hand_position(q2))
    assert not np.array_equal(kept, hand)


def test_trajectory_placements_equal_one_pass_per_sample():
    rng = np.random.default_rng(5)
    for arm in (MODEL, human_description_arm()):
        q = np.array([arm.random_q(rng) for _ in range(6)])
        out = arm.placements(q, ("shoulder", "elbow", "hand"))
        for k in range(q.shape[0]):
            arm.update(q[k])
            for f, (p, r) in out.items():
                np.testing.assert_allclose(p[k], arm.position(f), atol=1e-13)
                np.testing.assert_allclose(r[k], arm.rotation(f), atol=1e-13)
    with pytest.raises(SynergyInputError, match="q: expected shape"):
        MODEL.placements(np.zeros((3, MODEL.nq + 1)), ("hand",))


def test_trajectory_joint_axes_equal_one_pass_per_sample():
    rng = np.random.default_rng(6)
    for arm in (MODEL, human_description_arm()):
        q = np.array([arm.random_q(rng) for _ in range(6)])
        idx = np.arange(arm.nq)[::2]
        axes = arm.joint_axes(q, idx)
        assert axes.shape == (6, 3, idx.size)
        for k in range(q.shape[0]):
            arm.update(q[k])
            np.testing.assert_allclose(axes[k], arm.axis(idx), atol=1e-13)
    with pytest.raises(SynergyInputError, match="q: expected shape"):
        MODEL.joint_axes(np.zeros((3, MODEL.nq + 1)), [0])


def test_unknown_frame_in_a_reader_is_a_model_error():
    with pytest.raises(ModelError, match="'nose'"):
        MODEL.position("nose")
    with pytest.raises(ModelError, match="reference"):
        MODEL.jacobian("hand", "body")


def test_human_description_bad_choices_name_the_field(tmp_path):
    with pytest.raises(ModelError, match="side: 'middle'"):
        human_description_arm(side="middle")
    with pytest.raises(ModelError, match="prosthesis: joint 'knee_Z'"):
        human_description_arm(prosthesis=("knee_Z",))
    with pytest.raises(ModelError, match="trunk: joint 'left_hip_Z'"):
        human_description_arm(trunk=("left_hip_Z",))
    with pytest.raises(ModelError, match="not found"):
        human_description_arm(urdf=tmp_path / "none.urdf")
    right = human_description_arm(side="right", prosthesis=("elbow_Z", "wrist_Z"))
    assert right.groups["prosthesis"] == ["right_elbow_Z", "right_wrist_Z"]


def test_trajectory_placements_about_tilted_axes_equal_pinocchio(tmp_path):
    """Joints about axes that are not frame axes (Rodrigues branch of placements)."""
    from toolkit.arm.urdf import build_urdf

    text = build_urdf(DEFAULT_SUBJECT, Prosthesis())
    text = text.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0.6 0.8"/>', 1)
    text = text.replace('<axis xyz="0 0 1"/>', '<axis xyz="0.48 0.6 0.64"/>', 1)
    path = tmp_path / "tilted.urdf"
    path.write_text(text)
    arm = ArmModel.from_urdf(path)
    assert np.sum(np.count_nonzero(arm.axis_local, axis=1) > 1) == 2
    q = np.array([arm.random_q(np.random.default_rng(k)) for k in range(5)])
    out = arm.placements(q, ("elbow", "hand"))
    for k in range(q.shape[0]):
        arm.update(q[k])
        for f, (p, r) in out.items():
            np.testing.assert_allclose(p[k], arm.position(f), atol=1e-13)
            np.testing.assert_allclose(r[k], arm.rotation(f), atol=1e-13)


def test_a_pickled_model_computes_like_the_original():
    # Process and Dask executors pickle models: the copy's readers must follow its own updates
    # (pickled views into the Pinocchio data would be frozen copies of the pickled state).
    import pickle

    arm = ArmModel.from_subject(Subject.from_height(1.68, name="p"))
    arm.update(arm.neutral() + 0.3)
    copy = pickle.loads(pickle.dumps(arm))
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = np.clip(arm.neutral() + rng.normal(0.0, 0.4, arm.nq), arm.lower, arm.upper)
        arm.update(q)
        copy.update(q)
        for frame in ("shoulder", "elbow", "hand", "c7"):
            np.testing.assert_array_equal(copy.position(frame), arm.position(frame))
            np.testing.assert_array_equal(copy.rotation(frame), arm.rotation(frame))
        np.testing.assert_array_equal(copy.jacobian("hand"), arm.jacobian("hand"))
        assert copy.min_clearance(q[None])[1].distance == arm.min_clearance(q[None])[1].distance
