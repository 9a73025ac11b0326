"""Object assets: meshes, stable object-level grasps, and object-level task labels."""
