"""The sizes of the robot interface (``envs.robot.RobotEnv``), shared by the robots and the model.

Here, below both, so that the model can be built for a robot without importing
a simulator: a real arm and the sim agree on these, the policy reads them.
"""

#: dx, dy, dz, dyaw of the end-effector target and the gripper command.
ACTION_DIM = 5
#: EE xyz, sin/cos yaw, gripper opening, EE linear velocity, yaw rate, opening rate.
PROPRIO_DIM = 11
