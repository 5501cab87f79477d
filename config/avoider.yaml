# Defaults of the dyngrid_avoider node (VFH+ on local_map, for a Pioneer 3-DX).
# Use with: ros2 run dyngrid_ros avoider --ros-args --params-file config/avoider.yaml
# /**/: the node's parameters under any namespace (-r __ns:=/robot1 too), as rcl matches them.
# VFH+'s own parameters first, then driving and the extras, each group saying what it is
# for, then the node's own (avoider --help lists them in the same groups and order).
/**/dyngrid_avoider:
  ros__parameters:
    vfh:
      # -- VFH+'s own (Ulrich and Borenstein 1998): the robot, the polar histogram and its thresholds, the valleys, the cost of a direction
      # radius of the circle around the robot body (m; Pioneer 3-DX: its swing radius, 0.267)
      robot_radius: 0.27
      # extra distance kept from obstacles, added to the radius (m)
      safety_distance: 0.1
      # angular width of a histogram sector (degrees; must divide 360)
      sector_width: 5.0
      # radius of the active window around the robot (m)
      window_radius: 1.5
      # tau_low: a sector below it is free (m of certain obstacle)
      threshold_low: 0.02
      # tau_high: a sector above it is blocked (m of certain obstacle); between the two it keeps its last state
      threshold_high: 0.04
      # s_max: a valley wider than this is wide (degrees)
      wide_valley: 80.0
      # mu1: cost of a candidate per radian away from the goal
      goal_weight: 5.0
      # mu2: cost of a candidate per radian away from the heading
      heading_weight: 2.0
      # mu3: cost of a candidate per radian away from the last direction
      previous_weight: 2.0
      # -- driving: the command from the chosen direction and the clearance ahead
      # highest forward speed commanded (m/s)
      max_speed: 0.4
      # highest turn rate commanded (rad/s); the turning radius at speed v is v / max_turn_rate
      max_turn_rate: 1.0
      # turn rate per radian of heading error (1/s)
      turn_gain: 1.5
      # clearance ahead below which the robot does not move forward (m)
      stop_distance: 0.15
      # clearance ahead from which the robot drives at full speed (m)
      slowdown_distance: 1.0
      # distance to the goal at which it is reached (m)
      goal_tolerance: 0.2
      # -- extra, for a sonar grid: which cells are obstacles
      # certainty given to unknown cells (0: unknown is free, 1: unknown is occupied)
      unknown_certainty: 0.0
      # certainty from which a cell is an obstacle for the clearance and the turning mask
      obstacle_certainty: 0.5
      # -- extra, for people and other moving things: seen farther, and coming before the map is sure of them
      # cells that became obstacles within vfh.moving_memory of being seen free (something moving) count up to this distance (m); at or below vfh.window_radius: no farther than the others
      moving_window: 4.0
      # how recently a cell must have been seen free to count as moving (s); 0: none
      moving_memory: 1.0
      # a cell of at least this value (0..100) that a grid of the last vfh.rise_memory s showed at most vfh.rise_from is rising, something coming that the map has not made certain yet: it counts as moving, with a certainty of at least vfh.rise_certainty; above 100: nothing rises
      rise_value: 10.0
      # the value (0..100) a cell must have been at most to be rising (clearly empty)
      rise_from: 5.0
      # how recently a cell must have been at most vfh.rise_from to be rising (s)
      rise_memory: 0.3
      # the least certainty of a rising cell
      rise_certainty: 0.8
      # -- extra, for a thin obstacle that a sonar map loses as the robot comes near: held for the clearance ahead
      # an obstacle cell (certainty at least vfh.obstacle_certainty) stays one for the clearance ahead and the stop distance this long (s) after a grid last showed it so, unless a grid since showed it free (at most 35); 0: off
      hold_time: 3.0
      # -- extra, for passing something moving on the side away from it (off by default)
      # something moving (moving or rising cells) ahead within this distance (m) of the line from the robot towards the goal is passed on one side, the side away from it: the directions on its side are not taken, and the way past it is as far from it as the valley allows (at most vfh.wide_valley / 2 from its border); 0: off
      pass_band: 0.0
      # only the moving cells this near (m) say which side to pass on (farther, a sonar map shows a person walking at the robot no better than its phantoms)
      pass_window: 2.0
      # the evidence of which side something moving is on fades with this time constant (s): the passing side is kept that long after it was last seen
      pass_memory: 0.5
      # -- extra, for what the map does not show: a stall (driving on while the odometry stands still)
      # driving forward on command while the odometry stands still this long (s) means something the map does not show is in front: it is remembered there as an obstacle; 0: never
      stall_time: 1.0
      # how long such an unseen obstacle is remembered (s)
      stall_memory: 10.0
    # -- the node: its rate, its inputs, its frames and the goal
    # rate of the cmd_vel publication (Hz)
    control_rate: 10.0
    # a map or odometry older than this (s, by its stamp) stops the robot
    input_timeout: 1.0
    # frame that local_map, odom and goal_pose must be in
    map_frame: 'odom'
    # publish geometry_msgs/TwistStamped on cmd_vel instead of Twist
    cmd_vel_stamped: false
    # frame_id of a TwistStamped command
    base_frame: 'base_link'
    # goal [x, y] in map_frame (m); unset for none, [] clears it at run time (goal_pose sets one too)
    # goal: [3.0, 0.5]
