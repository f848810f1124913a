"""TrajOpt and Guided TrajOpt: sequential convex optimisation of joint-space trajectories."""
