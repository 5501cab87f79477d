"""
The sonar-world simulator behind ``dyngrid simulate``.

:mod:`~dyngrid_ros.sim.world` (walls, boxes, people, doors; ray casting),
:mod:`~dyngrid_ros.sim.robot` (trajectories, odometry),
:mod:`~dyngrid_ros.sim.sonar_physics` (readings, firing schedule),
:mod:`~dyngrid_ros.sim.groundtruth` (true occupancy grids),
:mod:`~dyngrid_ros.sim.scenes` (the scenes) and
:mod:`~dyngrid_ros.sim.simulator` (a whole run into a bag). No ROS import.
"""

from __future__ import annotations
