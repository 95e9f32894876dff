"""From actions to robot motion: the planning model and checker, grasps, IK, motion, timing, the lowering
of one action, the physics simulation and its verdict, trajectory export, and the one episode loop
(`tamp.episode`) that executes action sequences.  Imports `core` and `scenes`."""
