"""What the three programs (sitl, autopilot, guidance) agree on, defined once.

* ``airframe`` and ``airframes/*.toml``: the vehicle every program reads (plant, mixer, model).
* ``frames``, ``records``, ``actuator_controls``: the paper's frames against MAVLink's NED/FRD, the
  typed records handed across each program's edge, and the SET_ACTUATOR_CONTROL_TARGET normalisation.
* ``mavlink``, ``px4``, ``geodesy``: the dialect and UDP endpoints, PX4's custom modes, home and the
  local NED frame.
* ``bus``: the zenoh session set-up and key names (DESIGN §7).
* ``truth``: the ground-truth log the simulator writes and the tools read.

The programs never import each other; they import this package and talk over MAVLink and zenoh.
"""
