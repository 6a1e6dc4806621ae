"""Files both sides of vsa_control share: where the package's URDFs and params live.

Neither the controller nor the plant imports the other; both resolve the package's shared
files (URDF, params YAML) through this module. It knows no ROS and no physics.
"""
