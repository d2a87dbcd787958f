"""Which collision geometry of a robot counts as EE and which as body, read from the URDF
link tree (the portions of :class:`rwoa.robot.RobotModel`).

* **EE portion**: the link that carries the EE frame and every link below it in the
  URDF tree (hand, fingers). If that link has no collision geometry, the nearest
  ancestor link that has some takes its place (e.g. a TCP link without geometry).
* **body portion**: every other link that moves with at least one controlled joint.
  Links rigidly attached to the fixed base (the Panda's ``panda_link0``, a humanoid's
  legs when only the arm moves) are in neither portion: no joint motion can move them
  away from an obstacle.

Both can be overridden by link names.
"""

from __future__ import annotations

from collections.abc import Sequence
from xml.etree import ElementTree

import pinocchio as pin

from rwoa.errors import InvalidInput


def portions(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    urdf_path: str,
    ee_frame: str,
    ee_links: Sequence[str] | str | None = None,
    body_links: Sequence[str] | str | None = None,
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(ee_links, body_links)`` of the reduced ``model``: the defaults above, or the
    links given (checked against the model's links, and that no link is in both)."""
    links_with_geometry = {
        model.frames[g.parentFrame].name for g in collision_model.geometryObjects
    }
    link_names = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    parent_of, child_of_joint = _urdf_tree(urdf_path)
    ee_link = _ee_link(model, ee_frame, links_with_geometry, parent_of, child_of_joint)
    default_ee = [
        link
        for link in link_names
        if link in links_with_geometry and _is_below(link, ee_link, parent_of)
    ]
    moving = [
        link
        for link in link_names
        if link in links_with_geometry
        and model.frames[model.getFrameId(link, pin.FrameType.BODY)].parentJoint > 0
    ]
    ee_links_t = _check_links("ee_links", ee_links, link_names, default_ee)
    body_links_t = _check_links(
        "body_links", body_links, link_names, [k for k in moving if k not in ee_links_t]
    )
    overlap = set(ee_links_t) & set(body_links_t)
    if overlap:
        raise InvalidInput("body_links", sorted(overlap), "links not in the EE portion")
    return ee_links_t, body_links_t


# --- link tree helpers -------------------------------------------------------------------
# The link tree is read from the URDF itself: Pinocchio's reduced models can carry frames
# whose parent index points at themselves (locked joints' frames), so frame parents are
# not followed for anything but the user's operational frames.
def _urdf_tree(urdf_path: str) -> tuple[dict[str, str], dict[str, str]]:
    """``(parent link of each child link, child link of each joint)`` from the URDF."""
    root = ElementTree.parse(urdf_path).getroot()
    parent_of: dict[str, str] = {}
    child_of_joint: dict[str, str] = {}
    for joint in root.iter("joint"):
        parent = joint.find("parent")
        child = joint.find("child")
        if parent is None or child is None:
            continue
        parent_link, child_link = parent.get("link"), child.get("link")
        if parent_link is None or child_link is None:
            continue
        parent_of[child_link] = parent_link
        child_of_joint[joint.get("name", "")] = child_link
    return parent_of, child_of_joint


def _ee_link(
    model: pin.Model,
    ee_frame: str,
    links_with_geometry: set[str],
    parent_of: dict[str, str],
    child_of_joint: dict[str, str],
) -> str | None:
    """The link that carries the EE frame, moved up to the first one with geometry."""
    link: str | None
    if ee_frame in parent_of or ee_frame in parent_of.values():
        link = ee_frame
    elif ee_frame in child_of_joint:
        link = child_of_joint[ee_frame]
    else:  # an operational frame: follow frame parents (guarded against cycles)
        frame_id = model.getFrameId(ee_frame)
        seen: set[int] = set()
        while model.frames[frame_id].type != pin.FrameType.BODY and frame_id not in seen:
            seen.add(frame_id)
            frame_id = int(model.frames[frame_id].parentFrame)
        link = model.frames[frame_id].name
    while link is not None and link not in links_with_geometry:
        link = parent_of.get(link)
    return link


def _is_below(link: str, ancestor: str | None, parent_of: dict[str, str]) -> bool:
    current: str | None = link
    while current is not None:
        if current == ancestor:
            return True
        current = parent_of.get(current)
    return False


def _check_links(
    field: str, links: Sequence[str] | str | None, valid: list[str], default: list[str]
) -> tuple[str, ...]:
    if links is None:
        return tuple(default)
    if isinstance(links, str):
        links = [links]
    for link in links:
        if link not in valid:
            raise InvalidInput(field, link, f"link names of the model: {valid}")
    return tuple(links)


__all__ = ["portions"]
