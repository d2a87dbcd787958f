"""The EE / body portions of a robot (rwoa.robot.portions): defaults from the URDF link
tree, and overrides by link names."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa.robot import RobotModel, load_robot


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_panda_portions(panda):
    assert set(panda.ee_links) == {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert panda.body_links == tuple(f"panda_link{i}" for i in range(1, 8))
    # panda_link0 is bolted to the world: in neither portion, but still a geometry.
    assert "panda_link0_0" in panda.geometry_names
    assert not any(n.startswith("panda_link0") for n in panda.ee_geometries + panda.body_geometries)
    assert set(panda.ee_geometries) == {
        f"{link}_{k}"
        for link in ("panda_hand", "panda_leftfinger", "panda_rightfinger")
        for k in range(3)
    }
    assert len(panda.body_geometries) == 27
    # Every cylinder with its two end spheres became one capsule: 9 on the arm, 3 on the
    # hand and fingers.
    assert len(panda.collision_shapes) == 12
    assert "panda_hand_0+panda_hand_1+panda_hand_2" in panda.collision_shapes


def test_portions_can_be_overridden_by_link_names(panda):
    model = RobotModel.from_urdf(
        panda.urdf_path,
        panda.package_dirs,
        ee_frame="panda_hand",
        joints=panda.joint_names,
        locked=panda.locked,
        ee_offset=panda.ee_offset,
        ee_links=["panda_hand"],
    )
    assert model.ee_links == ("panda_hand",)
    assert "panda_leftfinger" in model.body_links and "panda_link7" in model.body_links
    only_wrist = RobotModel.from_urdf(
        panda.urdf_path,
        panda.package_dirs,
        ee_frame="panda_hand_tcp",  # a link without geometry: the hand's subtree is the EE
        joints=panda.joint_names,
        body_links=["panda_link6", "panda_link7"],
    )
    assert set(only_wrist.ee_links) == {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert only_wrist.body_links == ("panda_link6", "panda_link7")
    # Unlocked defaults: the neutral configuration, clipped into the limits.
    assert only_wrist.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    np.testing.assert_allclose(only_wrist.q_default[3], -0.0698)
