"""Reading robot model files: URDF, xacro, MJCF; continuous joints; the replay's geometry.

One module per job, apart from :class:`~stsmc_pin.robot.RobotModel`'s dynamics:

- :mod:`~stsmc_pin.models.urdf`: a URDF's structure (yourdfpy), every problem at once;
- :mod:`~stsmc_pin.models.xacro`: a xacro file expanded in this process;
- :mod:`~stsmc_pin.models.mjcf`: an MJCF file (Pinocchio and MuJoCo);
- :mod:`~stsmc_pin.models.continuous`: continuous joints as angles;
- :mod:`~stsmc_pin.models.geometry`: the meshes a replay draws, or stand-ins;
- :mod:`~stsmc_pin.models.check`: ``stsmc-pin check MODEL``.
"""
