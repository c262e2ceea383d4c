"""Real PX4 SITL (SIH) vehicles for a mission (``emcon-simhost mission --vehicles px4-sitl``):
the second :class:`~simhost.sitl.backend.VehicleBackend` beside ArduCopter SITL.

* :mod:`.process`: one ``bin/px4 -i N`` (folder, instance claim, our own MAVLink links, console).
* :mod:`.geodesy`: latitude/longitude on PX4's sphere, SIH's 1e-7 degree home.
* :mod:`.vehicle`: :class:`Px4Vehicle`, truth (HIL_STATE_QUATERNION), EKF, home, settling.
* :mod:`.fleet`: :class:`Px4Fleet`, the processes, the ground station's preparation, close.
* :mod:`.mission`, :mod:`.config`: the mission's hooks and options.

See docs/sitl.md (PX4 section).
"""
