"""Robot models: loading, limits, portions, kinematics and Jacobians (Section IV)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rwoa.errors import InvalidInput
from rwoa.robot import Pose, RobotModel, list_robots, load_robot, robot_data_dir
from rwoa.rotations import log_so3

STEP = 1e-6  # central finite-difference step [rad]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def talos7():
    return load_robot("talos_left_arm")


@pytest.fixture(scope="module")
def talos9():
    return load_robot("talos_left_arm", with_torso=True)


@pytest.fixture(params=["panda", "talos7", "talos9"])
def robot(request):
    return request.getfixturevalue(request.param)


def random_configurations(robot, count, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.q_lower, robot.q_upper, size=(count, robot.dof))


def unit(robot, i):
    e = np.zeros(robot.dof)
    e[i] = STEP
    return e


# --- named robots and attributes ---------------------------------------------------------
def test_list_robots_describes_each_named_robot():
    robots = {info.name: info for info in list_robots()}
    assert set(robots) == {"fr3", "panda", "talos_left_arm"}
    assert robots["fr3"].dof == 7 and robots["fr3"].ee_frame == "panda_hand"
    assert robots["panda"].dof == 7 and robots["panda"].ee_frame == "panda_hand"
    assert robots["talos_left_arm"].dof == 7
    assert all(info.description for info in robots.values())
    with pytest.raises(InvalidInput, match="panda"):
        load_robot("kuka")


def test_panda_attributes_come_from_the_urdf(panda):
    assert panda.name == "panda" and panda.dof == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    # Limits of the URDF (joint 4 and 6 are the asymmetric ones).
    np.testing.assert_allclose(panda.q_lower[[0, 3, 5]], [-2.8973, -3.0718, -0.0175])
    np.testing.assert_allclose(panda.q_upper[[0, 3, 5]], [2.8973, -0.0698, 3.7525])
    np.testing.assert_allclose(panda.dq_max, [2.175] * 4 + [2.61] * 3)
    # SRDF ready pose, inside the limits.
    np.testing.assert_allclose(panda.q_default, [0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398])
    assert np.all((panda.q_lower <= panda.q_default) & (panda.q_default <= panda.q_upper))
    assert panda.locked == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert panda.ee_frame == "panda_hand"
    np.testing.assert_allclose(panda.ee_offset, [0, 0, 0.1034])
    assert panda.urdf_path.endswith("panda_description/urdf/panda_collision.urdf")
    # package:// URIs resolve: <package dir>/example-robot-data/robots/...
    assert Path(panda.package_dirs[0], "example-robot-data", "robots") == robot_data_dir()


def test_metadata_rebuilds_the_model(panda):
    import json

    meta = json.loads(json.dumps(panda.metadata()))
    rebuilt = RobotModel.from_urdf(
        meta["urdf_path"],
        meta["package_dirs"],
        ee_frame=meta["ee_frame"],
        joints=meta["joint_names"],
        locked=meta["locked"],
        ee_offset=meta["ee_offset"],
    )
    q = random_configurations(panda, 1, seed=9)[0]
    np.testing.assert_allclose(rebuilt.ee_position(q), panda.ee_position(q), atol=1e-15)
    assert rebuilt.ee_geometries == tuple(meta["ee_geometries"])
    assert rebuilt.body_geometries == tuple(meta["body_geometries"])


def test_talos_models(talos7, talos9):
    arm = tuple(f"arm_left_{i}_joint" for i in range(1, 8))
    assert talos7.dof == 7 and talos7.joint_names == arm
    assert talos9.dof == 9 and talos9.joint_names == ("torso_1_joint", "torso_2_joint") + arm
    assert "gripper_left_fingertip_1_link" in talos7.ee_links
    assert "arm_left_7_link" in talos7.body_links
    # With a fixed torso the torso links cannot move: not in the body portion.
    assert "torso_2_link" not in talos7.body_links
    assert "torso_2_link" in talos9.body_links and "leg_left_1_link" not in talos9.body_links
    # Locked at the SRDF half-sitting pose.
    assert talos7.locked["leg_left_4_joint"] == pytest.approx(0.859395)
    assert talos7.locked["torso_2_joint"] == pytest.approx(0.006761)
    np.testing.assert_allclose(talos7.q_default[[0, 3]], [0.25847, -0.525366])


@pytest.mark.parametrize("with_torso", [False, True])
def test_reduced_talos_has_the_full_models_ee_pose(with_torso, talos7, talos9):
    reduced = talos9 if with_torso else talos7
    full = pin.buildModelFromUrdf(reduced.urdf_path)
    data = full.createData()
    frame = full.getFrameId("gripper_left_base_link")
    offset = pin.SE3(np.eye(3), reduced.ee_offset)
    for q in random_configurations(reduced, 20, seed=3):
        q_full = pin.neutral(full)
        values = dict(reduced.locked) | dict(zip(reduced.joint_names, q, strict=True))
        for name, value in values.items():
            q_full[full.joints[full.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(full, data, q_full)
        expected = data.oMf[frame] * offset
        pose = reduced.ee_pose(q)
        np.testing.assert_allclose(pose.position, expected.translation, atol=1e-12)
        np.testing.assert_allclose(pose.rotation, expected.rotation, atol=1e-12)


# --- kinematics --------------------------------------------------------------------------
def dh_flange(q):
    """Panda flange from Franka's published modified (Craig) DH table, in numpy."""
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]

    def rot_x(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rot_z(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans(x, z):
        out = np.eye(4)
        out[0, 3], out[2, 3] = x, z
        return out

    pose = np.eye(4)
    for i in range(7):
        pose = pose @ rot_x(alpha[i]) @ trans(a[i], 0) @ rot_z(q[i]) @ trans(0, d[i])
    return pose @ trans(0, 0.107)


def test_panda_flange_matches_the_dh_table(panda):
    known = [np.zeros(7), panda.q_default, np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.2, -0.6])]
    for q in known + list(random_configurations(panda, 10, seed=4)):
        expected = dh_flange(q)
        pose = panda.frame_pose(q, "panda_link8")
        np.testing.assert_allclose(pose.position, expected[:3, 3], atol=1e-12)
        np.testing.assert_allclose(pose.rotation, expected[:3, :3], atol=1e-12)
    # The ready pose puts the flange at the well-known (0.307, 0, 0.590).
    np.testing.assert_allclose(
        panda.frame_pose(panda.q_default, "panda_link8").position, [0.3069, 0, 0.5903], atol=2e-4
    )


def test_ee_point_is_the_franka_tcp(panda):
    for q in random_configurations(panda, 5, seed=5):
        pose = panda.ee_pose(q)
        assert isinstance(pose, Pose)
        tcp = panda.frame_pose(q, "panda_hand_tcp")
        np.testing.assert_allclose(pose.position, tcp.position, atol=1e-12)
        np.testing.assert_allclose(pose.rotation, tcp.rotation, atol=1e-12)
        np.testing.assert_allclose(panda.ee_position(q), pose.position)


def test_ee_jacobian_matches_finite_differences(robot):
    for q in random_configurations(robot, 50, seed=6):
        jacobian = robot.ee_jacobian(q)
        assert jacobian.shape == (6, robot.dof)
        numeric = np.empty((6, robot.dof))
        for i in range(robot.dof):
            plus, minus = robot.ee_pose(q + unit(robot, i)), robot.ee_pose(q - unit(robot, i))
            numeric[:3, i] = (plus.position - minus.position) / (2 * STEP)
            numeric[3:, i] = log_so3(plus.rotation @ minus.rotation.T) / (2 * STEP)
        np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_point_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(7)
    links = robot.body_links + robot.ee_links
    for q in random_configurations(robot, 50, seed=8):
        link = links[rng.integers(len(links))]
        local = rng.uniform(-0.1, 0.1, 3)  # a material point of the link, in its frame

        def material_point(q_, link=link, local=local):
            pose = robot.frame_pose(q_, link)
            return pose.rotation @ local + pose.position

        jacobian = robot.point_jacobian(q, link, material_point(q))
        assert jacobian.shape == (3, robot.dof)
        numeric = np.stack(
            [
                (material_point(q + unit(robot, i)) - material_point(q - unit(robot, i)))
                / (2 * STEP)
                for i in range(robot.dof)
            ],
            axis=1,
        )
        np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_point_jacobian_of_a_fixed_link_is_zero(panda):
    jacobian = panda.point_jacobian(panda.q_default, "panda_link0", [0.1, 0.0, 0.05])
    np.testing.assert_array_equal(jacobian, np.zeros((3, 7)))


def test_locked_finger_opening_moves_the_fingers():
    closed = load_robot("panda", finger_opening=0.0)
    opened = load_robot("panda", finger_opening=0.04)
    q = closed.q_default
    for model, opening in ((closed, 0.0), (opened, 0.04)):
        hand = model.frame_pose(q, "panda_hand")
        finger = model.frame_pose(q, "panda_leftfinger")
        np.testing.assert_allclose(
            hand.rotation.T @ (finger.position - hand.position), [0, opening, 0.0584], atol=1e-12
        )
    with pytest.raises(InvalidInput, match="finger_opening"):
        load_robot("panda", finger_opening=0.05)


# --- bad input ---------------------------------------------------------------------------
def test_bad_configurations_raise_invalid_input(panda):
    for q in ([0.0] * 6, np.zeros(8), np.full(7, np.nan), np.r_[np.zeros(6), np.inf], "abc"):
        with pytest.raises(InvalidInput) as info:
            panda.ee_position(q)
        assert info.value.field == "q"
    with pytest.raises(InvalidInput, match="panda_joint1"):
        panda.ee_jacobian(np.zeros(6))
    with pytest.raises(InvalidInput):
        panda.evaluate(np.full(7, np.nan), [], 0.1)
    with pytest.raises(InvalidInput):
        panda.evaluate(panda.q_default, [], -0.1)
    # A list is fine.
    np.testing.assert_allclose(
        panda.ee_position(list(panda.q_default)), panda.ee_position(panda.q_default)
    )


def test_unknown_names_raise_invalid_input_listing_the_valid_ones(panda):
    common = {"urdf_path": panda.urdf_path, "package_dirs": panda.package_dirs}
    joints = panda.joint_names
    with pytest.raises(InvalidInput, match="panda_hand_tcp") as info:
        RobotModel.from_urdf(**common, ee_frame="hand", joints=joints)
    assert info.value.field == "ee_frame"
    with pytest.raises(InvalidInput, match="panda_joint7") as info:
        RobotModel.from_urdf(**common, ee_frame="panda_hand", joints=[*joints[:6], "joint7"])
    assert info.value.field == "joints"
    with pytest.raises(InvalidInput, match="panda_finger_joint1") as info:
        RobotModel.from_urdf(**common, ee_frame="panda_hand", joints=joints, locked={"f": 0.0})
    assert info.value.field == "locked"
    with pytest.raises(InvalidInput, match="panda_link3") as info:
        RobotModel.from_urdf(**common, ee_frame="panda_hand", joints=joints, ee_links=["hand"])
    assert info.value.field == "ee_links"
    with pytest.raises(InvalidInput, match="panda_link5") as info:
        panda.point_jacobian(panda.q_default, "link5", np.zeros(3))
    assert info.value.field == "link"
    with pytest.raises(InvalidInput, match="panda_link8"):
        panda.frame_pose(panda.q_default, "flange")
    with pytest.raises(InvalidInput, match="tree order"):
        RobotModel.from_urdf(**common, ee_frame="panda_hand", joints=joints[::-1])
    with pytest.raises(InvalidInput):
        RobotModel.from_urdf("/no/such.urdf", [], ee_frame="x", joints=["y"])
