"""Derivation of any gimbal described by a gimbal file (build time, SymPy).

The steps, one module each, in the order they run:

- ``chain``: the frames and input symbols of a description (a plain dict, the
  run time's ``GimbalDescription.to_dict()``);
- ``kinematics``: each body's inertial angular velocity and acceleration;
- ``bodies``: inertia tensors about the common centre O (centre-of-mass offsets);
- ``specific_force``: the uniform field a_O - g that acts on an unbalanced body;
- ``friction``: the joint torques, motor minus friction, about the signed axes;
- ``dynamics``: Newton-Euler about O, giving M(q) and h with M ddq = h;
- ``lagrange``: the second, independent route to M and h;
- ``los``: the joint rates that hold the camera's attitude or line of sight;
- ``energy``: kinetic and potential energy;
- ``functions``: CasADi functions of the contract; ``export``: the stamped folder.

Nothing here imports the run time (``isp_codegen``): data flows one way.
"""
