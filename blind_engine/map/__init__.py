"""The robot's map: a three-state voxel grid and the signed distance to what it holds."""
