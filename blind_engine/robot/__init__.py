"""The robot as the planner knows it: its model, frame kinematics, spheres, IK, self-collision."""
