"""Vehicle model (paper Section 2): kinematics, rigid body, hydrodynamics, restoring
forces, parameter schedules and the environment (current, cable force)."""
