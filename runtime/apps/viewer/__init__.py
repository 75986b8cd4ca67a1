"""``teleimpedance view``: the rig, live or recorded, in Rerun's web viewer; and MuJoCo's window on a simulated
follower (docs/viewer.md). An application: nothing here runs inside a control loop but
:class:`~.mujoco_window.MujocoWindow`'s one ``qpos`` copy per step."""
