"""Everything that talks to PyBullet: physics client, robot, gripper, wrench sensing, worlds."""
