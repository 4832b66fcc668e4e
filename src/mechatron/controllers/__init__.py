"""Control laws as numba functions ``control(theta, e, de, ie, Jy, u)``.

Convention: the controller's gains are the *last* entries of the design's kernel
parameter vector ``theta``, as ``[kp1, ki1, kd1, kp2, ki2, kd2, ...]`` (one triple per
controlled output), so any plant can be paired with any controller.
"""

from mechatron.controllers.pid import (dead_zone, dead_zone_inverse, joint_pid, joint_pid_dead_zone, joint_pid_lanes,
                                      operational_space_pid, operational_space_pid_lanes, pid_gain_names, summed_pid,
                                      summed_pid_lanes)

__all__ = ["dead_zone", "dead_zone_inverse", "joint_pid", "joint_pid_dead_zone", "joint_pid_lanes", "operational_space_pid",
           "operational_space_pid_lanes",
           "pid_gain_names", "summed_pid", "summed_pid_lanes"]
