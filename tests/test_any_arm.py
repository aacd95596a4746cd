"""Any arm through one servo interface: the built-in arms (reduced and full Gen3, KUKA iiwa,
3-DoF arm3) track on the Rust plant, a scenario whose URDF is a file the package does not ship
runs from the CLI, and a URDF with extra joints (a prismatic finger, a fixed camera mount) works
once those are locked — on both plants."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import uvs
from uvs.lab import LabRun
from uvs.robots import urdf_tools

NEW_ARMS = ("arm3-wang-liu", "iiwa-ibvs", "iiwa-wang-liu", "gen3-7dof-wang-liu")


@pytest.mark.parametrize("name", NEW_ARMS)
def test_every_new_arm_tracks_on_the_rust_plant(name):
    sc = uvs.scenarios.load(name)
    logs, m = uvs.run_rust(sc)
    n = len(sc["robot"]["active_joints"])
    assert logs["q"].shape[1] == logs["tau"].shape[1] == n
    assert m["rms_px_last"] < 1.0, m
    assert m["torque_within_limits"]
    # the law really moved the arm along the trajectory (not a trivially held pose)
    assert np.ptp(logs["desired"], axis=0).max() > 100.0


def test_laws_are_listed_with_their_kinds():
    kinds = [k for k, _ in uvs.scenarios.laws()]
    assert kinds == ["leite", "wang-liu", "ibvs", "joint-tracking"]


def test_leite_refuses_an_arm_it_was_not_written_for():
    sc = uvs.scenarios.load("leite-translation")
    d = dict(sc)
    d["robot"] = dict(sc["robot"], active_joints=[f"joint_{i}" for i in range(1, 8)], locked={})
    d["robot"]["initial_q"] = [0.2, 0.3, 0.0, 1.8, 0.0, -2.1, 0.0]
    d["robot"]["tau_limit"] = [39.0] * 4 + [9.0] * 3
    with pytest.raises(ValueError, match="reduced Gen3"):
        uvs.ScenarioController(d)


def _arm_with_extras(folder):
    """arm3 plus a prismatic finger on the end effector and a fixed camera mount on the base."""
    root = ET.parse(urdf_tools.resolve_urdf("arm3")).getroot()
    ET.SubElement(root, "link", name="finger")
    inertial = ET.SubElement(root.find("link[@name='finger']"), "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value="0.05")
    ET.SubElement(
        inertial, "inertia", ixx="1e-5", ixy="0", ixz="0", iyy="1e-5", iyz="0", izz="1e-5"
    )
    j = ET.SubElement(root, "joint", name="finger_joint", type="prismatic")
    ET.SubElement(j, "parent", link="ee_link")
    ET.SubElement(j, "child", link="finger")
    ET.SubElement(j, "origin", xyz="0 0 0.03", rpy="0 0 0")
    ET.SubElement(j, "axis", xyz="0 1 0")
    ET.SubElement(j, "limit", lower="0", upper="0.04", effort="5", velocity="0.1")
    ET.SubElement(root, "link", name="mount")
    j = ET.SubElement(root, "joint", name="mount_joint", type="fixed")
    ET.SubElement(j, "parent", link="base_link")
    ET.SubElement(j, "child", link="mount")
    ET.SubElement(j, "origin", xyz="0.1 0 0.05", rpy="0 0 0")
    path = folder / "my_arm.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def _scenario_file(folder, urdf_name: str, extra_robot: str = "") -> object:
    text = uvs.scenarios.path("arm3-wang-liu").read_text()
    text = text.replace('urdf = "arm3"', f'urdf = "{urdf_name}"')
    text = re.sub(r"(tip_link = \"ee_link\"\n)", r"\1" + extra_robot, text)
    text = text.replace('name = "arm3-wang-liu"', 'name = "my-arm"')
    path = folder / "my-arm.toml"
    path.write_text(text)
    return path


def test_cli_runs_a_scenario_whose_urdf_is_not_shipped(tmp_path):
    shutil.copy(urdf_tools.resolve_urdf("arm3"), tmp_path / "my_arm.urdf")
    cfg = _scenario_file(tmp_path, "my_arm.urdf")  # relative to the scenario file
    out = subprocess.run(
        [sys.executable, "-m", "uvs.cli", "run", "--config", str(cfg), "--plant", "rust"],
        capture_output=True,
        text=True,
        cwd="/",
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    rms = float(re.search(r"rms_px_last\s+([0-9.e+-]+)", out.stdout).group(1))
    assert rms < 1.0
    # the same file through the Python API, with the URDF resolved against the TOML's folder
    sc = uvs.scenarios.load(cfg)
    assert sc["robot"]["urdf"] == str((tmp_path / "my_arm.urdf").resolve())


def test_extra_joints_work_when_locked_on_both_plants(tmp_path):
    _arm_with_extras(tmp_path)
    cfg = _scenario_file(tmp_path, "my_arm.urdf", "")
    sc = uvs.scenarios.load(cfg)
    # a movable joint that is neither active nor locked is refused with its name
    with pytest.raises(ValueError, match="finger_joint"):
        uvs.ScenarioController(sc)
    sc = uvs.scenarios.load(cfg, {"robot": {"locked": {"finger_joint": 0.02}}})
    ctl = uvs.ScenarioController(sc)
    assert ctl.dof == 3
    logs, mr = uvs.run_rust(sc, duration=2.0)
    run = LabRun(sc, duration=2.0, vision="ideal")
    try:
        m = run.run(progress=False)
    finally:
        run.close()
    np.testing.assert_allclose(run.logs["error_px"], logs["error_px"], atol=5e-4)
    np.testing.assert_allclose(run.logs["q"], logs["q"], atol=1e-5)
    assert abs(m["rms_px_last"] - mr["rms_px_last"]) < 1e-4


def test_lab_urdf_bakes_locked_joints_into_fixed_origins(tmp_path):
    """The derived URDF the lab loads (locked joints fixed) has the kinematics of the original
    with those joints held: the Rust model of both agrees to 1e-12."""
    path = _arm_with_extras(tmp_path)
    robot = {
        "urdf": str(path),
        "tip_link": "ee_link",
        "locked": {"finger_joint": 0.03, "joint_2": -0.4},
        "marker_offset": [0.01, 0.0, 0.0],
        "marker_rpy": [0.0, 1.5707963267948966, 0.0],
    }
    derived, marker_link = urdf_tools.lab_urdf(robot)
    assert marker_link == urdf_tools.MARKER_LINK
    held = uvs.Robot.from_urdf(
        path, tip_link="ee_link", locked={"finger_joint": 0.03, "joint_2": -0.4}
    )
    fixed = uvs.Robot.from_urdf(derived, tip_link="ee_link")
    assert fixed.joint_names == held.joint_names == ["joint_1", "joint_3"]
    for q in ([0.3, -0.7], [-1.0, 1.2]):
        np.testing.assert_allclose(fixed.fk(q, "ee_link"), held.fk(q, "ee_link"), atol=1e-12)
        np.testing.assert_allclose(fixed.gravity(q), held.gravity(q), atol=1e-9)
    # the same content is cached once (content-addressed)
    again, _ = urdf_tools.lab_urdf(robot)
    assert again == derived


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        m = urdf_tools.rpy_to_matrix(rpy)
        np.testing.assert_allclose(
            urdf_tools.rpy_to_matrix(urdf_tools.matrix_to_rpy(m)), m, atol=1e-12
        )
