"""UR3 robot model: constants, closed-form kinematics, retargeting, limits and export."""
