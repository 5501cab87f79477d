# Defaults of the dyngrid_mapper node: the Pioneer 3-DX ring of SPEC section 6.
# Use with: ros2 run dyngrid_ros mapper --ros-args --params-file config/pioneer16.yaml
# What a user sets: the rule, the grid, the rates, the topics and the ring, and each rule's own
# (only the selected rule's are declared; the others' are kept for a change of rule).
# The sonar model (sonar.*) is not here: it comes as a whole from its own file
# (config/sonar_default.yaml, the node's default, or a calibration's); docs/parameters.md.
# /**/: the node's parameters under any namespace (-r __ns:=/robot1 too), as rcl matches them.
/**/dyngrid_mapper:
  ros__parameters:
    # cell update rule; nav2 = nav2 RangeSensorLayer's model, ported (a baseline)
    rule: 'differential'
    # cell side (m)
    resolution: 0.05
    # side of the square robot-centred window (m)
    size: 10.0
    # rate of the local_map publication (Hz)
    publish_rate: 10.0
    # seconds between two forgetting steps
    forgetting_period: 1.0
    # how much newer than the last odometry (s) a reading may be and still be used
    odom_tolerance: 0.2
    # frame of the published grid (the odometry frame)
    map_frame: 'odom'
    # nav_msgs/Odometry topic
    odom_topic: 'odom'
    # x (m) of each sonar in the base frame, one per sonar topic
    sensor_x: [0.069, 0.114, 0.148, 0.166, 0.166, 0.148, 0.114, 0.069, -0.157, -0.203, -0.237, -0.255, -0.255, -0.237, -0.203, -0.157]
    # y (m) of each sonar in the base frame, one per sonar topic
    sensor_y: [0.136, 0.119, 0.078, 0.027, -0.027, -0.078, -0.119, -0.136, -0.136, -0.119, -0.078, -0.027, 0.027, 0.078, 0.119, 0.136]
    # yaw (rad) of each sonar in the base frame, one per sonar topic
    sensor_yaw: [1.5707963267948966, 0.8726646259971648, 0.5235987755982988, 0.17453292519943295, -0.17453292519943295, -0.5235987755982988, -0.8726646259971648, -1.5707963267948966, -1.5707963267948966, -2.2689280275926285, -2.6179938779914944, -2.9670597283903604, 2.9670597283903604, 2.6179938779914944, 2.2689280275926285, 1.5707963267948966]
    # sensor_msgs/Range topics, in the order of sensor_x/_y/_yaw
    sonar_topics: ['sonar_0', 'sonar_1', 'sonar_2', 'sonar_3', 'sonar_4', 'sonar_5', 'sonar_6', 'sonar_7', 'sonar_8', 'sonar_9', 'sonar_10', 'sonar_11', 'sonar_12', 'sonar_13', 'sonar_14', 'sonar_15']
    # one Range topic for the whole ring (a driver that tells the sonars apart by header.frame_id):
    # sonar_topics: ['sonar'] and the frame ids in ring order (empty by default, so left out here)
    # sonar_frames: ['sonar_0_link', 'sonar_1_link', ...]
    probabilistic:
      # p(occ | surface reading)
      p_occ: 0.7
      # p(occ | emptiness reading)
      p_free: 0.3
      # probabilities are clamped to [delta, 1 - delta]
      delta: 1.0e-07
      # forgetting step: log-odds *= decay (1 = no forgetting)
      decay: 1.0
    evidence:
      # m(F) of a surface reading; its m(E) is 0
      m_occ: 0.7
      # m(E) of an emptiness reading; its m(F) is 0
      m_emp: 0.7
      # stored masses are clamped to [delta, 1 - delta]
      delta: 1.0e-07
      # forgetting step: both masses *= decay (1 = no forgetting)
      decay: 1.0
    fuzzy:
      # occupied membership of a surface reading
      k_occ: 0.7
      # empty membership of an emptiness reading
      k_emp: 0.7
      # fuzzy union operator
      union: 'algebraic_sum'
      # weight of the new reading in weighted_average (Oriolo 1998)
      weight: 0.3
      # forgetting step: both memberships *= decay (1 = no forgetting)
      decay: 1.0
    histogramic:
      # largest certainty value CV
      cv_max: 15
      # CV increase for a surface reading
      increment: 3
      # CV decrease for an emptiness reading
      decrement: 1
      # forgetting step: CV = floor(CV * decay) (1 = no forgetting)
      decay: 1.0
    differential:
      # speed term: fraction of the way to certainty per reading
      speed: 0.4
      # run of same-sign readings after which seq(t) = 1
      seq_length: 3
      # forgetting step: e *= forgetting
      forgetting: 0.98
    majority:
      # number N of last observations each cell remembers
      memory: 10
      # accumulated evidence |S| up to which belief is 0
      noise_th: 2
      # accumulated evidence |S| from which belief is ±1
      saturation_th: 8
    markov:
      # p(occ | surface reading)
      p_occ: 0.7
      # p(occ | emptiness reading)
      p_free: 0.3
      # probabilities are clamped to [delta, 1 - delta]
      delta: 1.0e-07
      # forgetting step: p <- transition + (1 - 2 transition) p (0 = no forgetting)
      transition: 0.05
      # estimate every cell's entry and exit rates from the state changes it has shown (transition is the prior)
      adaptive: false
      # adaptive: weight of the prior rate, in forgetting steps
      prior_steps: 20.0
      # adaptive: belief at which a cell's state is occupied (or, negated, free)
      state_threshold: 0.5
    nav2:
      # phi_v (m) of the range weight delta(phi): evidence fades beyond about phi_v + 1 m
      phi: 1.2
      # how far outside the cone's triangle cells of its bounding box are updated (1 = the whole box, 0 = the triangle only)
      inflate_cone: 1.0
      # a cell is lethal (100) when its cost is above to_cost(mark_threshold)
      mark_threshold: 0.8
      # a cell is free (0) when its cost is below to_cost(clear_threshold)
      clear_threshold: 0.2
      # a no-echo reading clears the bounding box of its cone at max_range to cost 0; false drops it (sonar.clear_on_max_reading does not apply to nav2)
      clear_on_max_reading: false
