"""The viewer's 3D model is the follower's: geoms from the MJCF, posed by forward kinematics.

DOF angles mapped to qpos reproduce the angles through the world's own tendon map; the posed geoms sit where
the simulated world puts them for the same state; Rerun capsules cover MuJoCo's capsule segments; the arm's
joints solved from a reported pose reproduce that pose."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teleimpedance.hal_sim.world.sim_world import SimWorld
from teleimpedance.runtime.apps.viewer import scene3d
from teleimpedance.runtime.apps.viewer.geometry import (
    FINGERTIP_GEOMS,
    ArmIk,
    DofMap,
    ModelGeometry,
    arm_model,
    hand_model,
)

ANGLES = np.array([1.1, 0.4, 2.2, 0.9, 0.7, 1.2])  # rad: within every DOF's range (fingers 2.75, thumb 1.16/1.31)


def test_the_hand_has_every_visible_geom_and_no_floor():
    g = ModelGeometry(hand_model())
    names = [x.name for x in g.geoms]
    assert names[0] == "palm" and set(FINGERTIP_GEOMS) <= set(names)
    assert "floor" not in names  # a plane: decoration, not drawn
    assert {x.kind for x in g.geoms} == {"box", "capsule", "sphere"}
    assert len(names) == 12


def test_dof_angles_map_to_qpos_that_give_back_the_angles_and_the_worlds_pose():
    world = SimWorld(None)
    dof_map = DofMap(world.model)
    qpos = dof_map.qpos(ANGLES)
    np.testing.assert_allclose(world.dof_qpos @ qpos, ANGLES, atol=1e-12)  # the world's own tendon lengths
    # the coupling holds: every distal joint equals its proximal one (q_distal = 1 * q_proximal)
    m = world.model
    for finger in ("little", "ring", "middle", "index", "thumb"):
        prox = qpos[m.jnt_qposadr[m.joint(f"{finger}_proximal").id]]
        dist = qpos[m.jnt_qposadr[m.joint(f"{finger}_distal").id]]
        assert prox == pytest.approx(dist)
    # posed in the viewer's copy exactly as the world poses the same qpos
    world.data.qpos[:] = qpos
    mujoco.mj_kinematics(world.model, world.data)
    g = ModelGeometry(hand_model())
    poses = g.pose(qpos)
    for i, geom in enumerate(g.geoms):
        wid = world.model.geom(geom.name).id
        np.testing.assert_allclose(poses.centers[i], world.data.geom_xpos[wid], atol=1e-12)
        np.testing.assert_allclose(poses.rotations[i].reshape(9), world.data.geom_xmat[wid], atol=1e-12)


def test_a_closed_finger_moves_its_tip_toward_the_palm_side():
    g = ModelGeometry(hand_model())
    m = DofMap(g.model)
    tip = g.index("index_distal")
    open_x = g.pose(m.qpos(np.zeros(6))).centers[tip][0]
    closed_x = g.pose(m.qpos([0, 0, 0, 1.5, 0, 0])).centers[tip][0]
    assert closed_x > open_x + 0.02  # fingers curl toward +x, the palm's palmar side


def test_a_rerun_capsule_covers_the_mujoco_capsule_segment():
    g = ModelGeometry(hand_model())
    poses = g.pose(DofMap(g.model).qpos(ANGLES))
    placed = scene3d.placements(g, poses, scene3d.base_colors(g))["capsules"]
    shapes = scene3d.shapes(g)["capsules"]
    starts = placed.translations.as_arrow_array().to_numpy(zero_copy_only=False)
    starts = np.stack(starts) if starts.dtype == object else starts.reshape(-1, 3)
    quats = placed.quaternions.as_arrow_array().to_numpy(zero_copy_only=False)
    quats = np.stack(quats) if quats.dtype == object else quats.reshape(-1, 4)
    lengths = shapes.lengths.as_arrow_array().to_numpy()
    capsules = [i for i, x in enumerate(g.geoms) if x.kind == "capsule"]
    for k, i in enumerate(capsules):
        half = g.geoms[i].size[1]
        axis = poses.rotations[i][:, 2]
        # Rerun: from the translation along the rotated +z by `length`; MuJoCo: centre ± half-length along z
        x, y, z, w = quats[k]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
        rerun_axis = rot.reshape(3, 3)[:, 2]
        np.testing.assert_allclose(rerun_axis, axis, atol=1e-6)
        np.testing.assert_allclose(starts[k], poses.centers[i] - half * axis, atol=1e-6)
        np.testing.assert_allclose(starts[k] + lengths[k] * rerun_axis, poses.centers[i] + half * axis, atol=1e-6)


def test_the_arm_joints_solved_from_a_reported_pose_give_that_pose_back():
    model = arm_model()
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    ik = ArmIk(model)
    site = model.site("ee").id
    for offset in ([0.2, -0.1, 0.15, 0.1, -0.2, 0.3], [0.25, -0.05, 0.25, 0.0, -0.3, 0.4]):  # a path from home
        d.qpos[:] = model.key("home").qpos + np.array(offset)
        mujoco.mj_forward(model, d)
        q = ik.solve(d.site_xpos[site], d.site_xmat[site].reshape(3, 3))
        assert ik.residual < 1e-4
        g = ModelGeometry(model)
        g.pose(q)
        np.testing.assert_allclose(g.site_position("ee"), d.site_xpos[site], atol=2e-4)


def test_a_tendon_the_map_cannot_invert_is_refused_when_the_map_is_built():
    xml = """<mujoco><worldbody><body><joint name="a" axis="0 1 0"/><geom size="0.1"/>
      <body><joint name="b" axis="0 1 0"/><geom size="0.1"/></body></body></worldbody>
      <tendon><fixed name="t"><joint joint="a" coef="1"/><joint joint="b" coef="1"/></fixed></tendon></mujoco>"""
    with pytest.raises(ValueError, match="2 free joints"):
        DofMap(mujoco.MjModel.from_xml_string(xml), dofs=("t",))
