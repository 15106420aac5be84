"""A user's robot module that raises while it is imported (a driver missing on this machine): the bad-input case
`--env tests.user_parts_broken:make_robot` must name the module and its error in one line."""

raise RuntimeError("robot driver not found: /dev/ttyUSB0")

