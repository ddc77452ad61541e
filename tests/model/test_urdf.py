"""URDF out and in: round trip, pybullet loading, leg discovery, numerical fallback, bad files."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hexplan.errors import URDFError
from hexplan.model import LEG_NAMES, Hexapod


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_geometry_to_urdf_to_robot_gives_the_same_fk(robot: Hexapod, tmp_path: Path) -> None:
    loaded = Hexapod.from_urdf(write(tmp_path, robot.urdf()))
    assert loaded.analytic
    assert [leg.foot for leg in loaded.legs] == [f"{n}_foot" for n in LEG_NAMES]
    np.testing.assert_allclose(loaded.lower, robot.lower)
    rng = np.random.default_rng(0)
    for q in rng.uniform(robot.lower, robot.upper, size=(100, 6, 3)):
        np.testing.assert_allclose(
            loaded.foot_positions_in_body(q), robot.foot_positions_in_body(q), atol=1e-12
        )


def test_urdf_loads_in_pybullet_with_the_same_kinematics(robot: Hexapod, tmp_path: Path) -> None:
    pb = pytest.importorskip("pybullet")
    path = write(tmp_path, robot.urdf())
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        joints = {}
        links = {}
        for j in range(pb.getNumJoints(body, physicsClientId=client)):
            info = pb.getJointInfo(body, j, physicsClientId=client)
            joints[info[1].decode()] = (j, info[2])
            links[info[12].decode()] = j
        revolute = [n for n, (_, kind) in joints.items() if kind == pb.JOINT_REVOLUTE]
        assert len(revolute) == 18
        q = np.random.default_rng(1).uniform(robot.lower, robot.upper)
        for i, leg in enumerate(robot.legs):
            for j, name in enumerate(leg.joints):
                pb.resetJointState(body, joints[name][0], q[i, j], physicsClientId=client)
        feet = np.array(
            [
                pb.getLinkState(
                    body, links[leg.foot], computeForwardKinematics=True, physicsClientId=client
                )[4]
                for leg in robot.legs
            ]
        )
        np.testing.assert_allclose(feet, robot.foot_positions_in_body(q), atol=1e-6)
        femur = links[f"{LEG_NAMES[0]}_femur"]
        mass = pb.getDynamicsInfo(body, femur, physicsClientId=client)[0]
        assert mass == pytest.approx(robot.geometry.legs[0].femur_mass)
    finally:
        pb.disconnect(client)


def test_leg_order_is_found_from_geometry_not_names(robot: Hexapod, tmp_path: Path) -> None:
    text = robot.urdf()
    root = ET.fromstring(text)
    joints = root.findall("joint")
    for j in joints:  # shuffle the joints' order in the file
        root.remove(j)
    for j in joints[::-1]:
        root.append(j)
    text = ET.tostring(root, encoding="unicode")
    renames = {
        name: f"leg{k}"
        for k, name in enumerate(
            ["front_left", "rear_right", "middle_left", "front_right", "rear_left", "middle_right"]
        )
    }
    for old, new in renames.items():
        text = text.replace(old, new)
    loaded = Hexapod.from_urdf(write(tmp_path, text))
    expected = [renames[n] + "_foot" for n in LEG_NAMES]
    assert [leg.foot for leg in loaded.legs] == expected
    q = robot.neutral_configuration()
    np.testing.assert_allclose(
        loaded.foot_positions_in_body(q), robot.foot_positions_in_body(q), atol=1e-12
    )


def test_non_simple_legs_fall_back_to_numerical_ik(robot: Hexapod, tmp_path: Path) -> None:
    # offset every femur joint 1 cm up: no longer the closed-form coxa-femur-tibia shape
    text = re.sub(
        r'(<joint name="\w+_femur_joint" type="revolute">\s*<parent link="\w+"/>'
        r'<child link="\w+"/>\s*<origin xyz=")([^ ]+) 0\.0 0\.0"',
        r'\g<1>\g<2> 0.0 0.01"',
        robot.urdf(),
    )
    assert text.count(' 0.0 0.01"') == 6
    loaded = Hexapod.from_urdf(write(tmp_path, text))
    assert not loaded.analytic
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(loaded.lower * 0.5, loaded.upper * 0.5)
        target = loaded.foot_positions_in_body(q)
        np.testing.assert_allclose(target, loaded.reference_foot_positions_in_body(q))
        sol = loaded.inverse_kinematics_in_body(target, q_init=loaded.neutral_configuration())
        assert sol.solver == "numerical"
        assert sol.all_reachable, sol.reasons
        assert loaded.within_limits(sol.q).all()
        np.testing.assert_allclose(loaded.foot_positions_in_body(sol.q), target, atol=1e-6)
    far = loaded.inverse_kinematics_in_body(np.full((6, 3), 2.0))
    assert far.reasons == ("not_converged",) * 6
    assert loaded.within_limits(far.q).all()
    np.testing.assert_allclose(loaded.foot_jacobians(q), loaded.reference_foot_jacobians(q))


def drop_legs(text: str, legs: list[str]) -> str:
    root = ET.fromstring(text)
    for el in list(root):
        name = el.get("name", "")
        if any(name.startswith(leg) for leg in legs):
            root.remove(el)
    return ET.tostring(root, encoding="unicode")


def test_bad_urdfs_say_what_is_wrong(robot: Hexapod, tmp_path: Path) -> None:
    with pytest.raises(URDFError, match=r"URDF file '.*missing.urdf' does not exist"):
        Hexapod.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(URDFError, match=r"URDF is not valid XML"):
        Hexapod.from_urdf(write(tmp_path, "<robot><link></robot>"))
    with pytest.raises(URDFError, match=r"root element must be <robot>, got <sdf>"):
        Hexapod.from_urdf(write(tmp_path, "<sdf/>"))
    four = drop_legs(robot.urdf(), ["middle_left", "middle_right"])
    with pytest.raises(
        URDFError,
        match=r"six legs, each a chain of three revolute joints .* "
        r"found 4 such chain",
    ):
        Hexapod.from_urdf(write(tmp_path, four))
    two_joint = robot.urdf().replace(
        '<joint name="rear_left_tibia_joint" type="revolute">',
        '<joint name="rear_left_tibia_joint" type="fixed">',
    )
    with pytest.raises(
        URDFError, match=r"found 5 such chain.*rear_left_foot \(2 revolute joints\)"
    ):
        Hexapod.from_urdf(write(tmp_path, two_joint))
    continuous = robot.urdf().replace(
        '<joint name="front_left_coxa_joint" type="revolute">',
        '<joint name="front_left_coxa_joint" type="continuous">',
    )
    with pytest.raises(URDFError, match=r"'front_left_coxa_joint' is continuous"):
        Hexapod.from_urdf(write(tmp_path, continuous))
    with pytest.raises(URDFError, match=r"foot frame 'paw' is not a link of the URDF"):
        Hexapod.from_urdf(write(tmp_path, robot.urdf()), foot_frames=["paw"] * 6)


def test_explicit_foot_frames(robot: Hexapod, tmp_path: Path) -> None:
    feet = [f"{n}_foot" for n in reversed(LEG_NAMES)]
    loaded = Hexapod.from_urdf(write(tmp_path, robot.urdf()), foot_frames=feet)
    assert [leg.foot for leg in loaded.legs] == [f"{n}_foot" for n in LEG_NAMES]
