"""Odometry history: interpolation and the drop rules (SPEC §7)."""

from __future__ import annotations

import math

from dyngrid_ros.core.odometry import (odometry_yaw, OdometryHistory, wrap_angle,
                                       yaw_from_quaternion)
from hypothesis import given, strategies as st
import pytest


def test_linear_in_x_and_y():
    odom = OdometryHistory()
    odom.add(1.0, 0.0, 0.0, 0.0)
    odom.add(2.0, 1.0, -2.0, 0.0)
    pose = odom.pose(1.25)
    assert pose.x == pytest.approx(0.25) and pose.y == pytest.approx(-0.5)
    assert odom.pose(1.0).x == 0.0 and odom.pose(2.0).x == 1.0


def test_yaw_takes_the_shorter_arc_across_pi():
    odom = OdometryHistory()
    odom.add(0.0, 0.0, 0.0, math.radians(170))
    odom.add(1.0, 0.0, 0.0, math.radians(-170))
    yaw = odom.pose(0.5).yaw
    assert abs(wrap_angle(yaw - math.pi)) < 1e-9         # 180, not 0
    assert math.degrees(odom.pose(0.25).yaw) == pytest.approx(175.0)


@given(yaw0=st.floats(-10, 10), dyaw=st.floats(-3.1, 3.1), f=st.floats(0, 1))
def test_yaw_interpolation_stays_on_the_short_arc(yaw0, dyaw, f):
    odom = OdometryHistory()
    odom.add(0.0, 0.0, 0.0, yaw0)
    odom.add(1.0, 0.0, 0.0, yaw0 + dyaw)
    yaw = odom.pose(f).yaw
    assert -math.pi <= yaw < math.pi
    assert abs(wrap_angle(yaw - (yaw0 + f * dyaw))) < 1e-6


def test_stamps_outside_the_history():
    odom = OdometryHistory(tolerance=0.2, history=5.0)
    assert odom.check(1.0) == 'no_odometry'
    assert odom.lookup(1.0) == 'no_odometry'
    odom.add(10.0, 0.0, 0.0, 0.0)
    odom.add(11.0, 1.0, 0.0, 0.0)
    assert odom.check(9.99) == 'too_old'
    assert odom.check(11.2) is None
    assert odom.pose(11.2).x == 1.0                       # the last pose, held
    assert odom.check(11.21) == 'too_new'
    assert odom.lookup(11.21) == 'too_new'
    for k in range(2, 200):
        odom.add(10.0 + 0.1 * k, 0.0, 0.0, 0.0)
    assert odom.check(10.0 + 19.9 - 5.01) == 'too_old'    # older than the kept history
    assert odom.check(10.0 + 19.9 - 4.99) is None
    assert len(odom) < 100


@pytest.mark.parametrize('values', [(math.nan, 0, 0, 0), (1, math.inf, 0, 0),
                                    (1, 0, -math.inf, 0), (1, 0, 0, math.nan)])
def test_not_finite_poses_are_refused(values):
    odom = OdometryHistory()
    odom.add(0.0, 0.0, 0.0, 0.0)
    assert odom.add(*values) == 'odom_not_finite'
    assert len(odom) == 1


def test_out_of_order_is_refused_and_repeated_stamp_replaces():
    odom = OdometryHistory()
    odom.add(1.0, 0.0, 0.0, 0.0)
    assert odom.add(0.5, 5.0, 0.0, 0.0) == 'odom_out_of_order'
    assert odom.add(1.0, 2.0, 0.0, 0.0) is None
    assert len(odom) == 1 and odom.latest[1].x == 2.0


def test_a_jump_restarts_the_history():
    odom = OdometryHistory(jump=5.0)
    odom.add(0.0, 0.0, 0.0, 0.0)
    assert odom.add(0.1, 3.0, 4.0, 0.0) is None           # exactly 5 m: not a jump
    assert odom.add(0.2, 3.0, 9.1, 0.0) == 'jump'
    assert len(odom) == 1
    assert odom.check(0.15) == 'too_old'


@pytest.mark.parametrize('yaw', [0.0, 0.3, -1.2, 3.1, -3.1])
def test_yaw_from_quaternion(yaw):
    q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    assert yaw_from_quaternion(*q) == pytest.approx(yaw)
    # The node normalises first: a scaled quaternion has the same yaw.
    assert odometry_yaw(*(3.0 * v for v in q)) == pytest.approx(yaw)


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, math.nan, 1.0),
                               (0.0, math.inf, 0.0, 1.0)])
def test_odometry_yaw_of_a_bad_quaternion_is_none(q):
    assert odometry_yaw(*q) is None
