# The sonar model of the dyngrid_mapper node as it ships (the node's defaults): sonar.* only.
# A model is set as a whole, from a file like this one (the paper's, or the one dyngrid
# calibrate writes for a robot), after the robot's file:
#   ros2 run dyngrid_ros mapper --ros-args --params-file config/pioneer16.yaml \
#       --params-file config/sonar_default.yaml
# The node declares these read-only: they take their value at start-up. docs/parameters.md.
/**/dyngrid_mapper:
  ros__parameters:
    sonar:
      # width w (m) of the band of surface evidence around the range; 0 = one cell, max(resolution, 0.05) (the paper)
      arc_width: 0.15
      # full cone angle (rad) used instead of the message's; 0 = from the message
      field_of_view: 0.0
      # a reading at or beyond max_range (or +inf) clears the cone up to max_range; false drops it
      clear_on_max_reading: true
      # cells touched: the whole cone, or only those on the acoustic axis (Borenstein)
      beam: 'cone'
      # uniform: |o| = 1 in the whole cone (the paper); tapered: |o| falls off with the angle from the axis and with range
      evidence_profile: 'tapered'
      # share of the arc width that lies beyond the range (0.5 = centred on it, the paper): the echo is the nearest surface in the cone, so the obstacle is at the range or behind it
      arc_behind: 0.625
      # fraction of the cone angle, centred on the acoustic axis, that gets surface evidence on the arc (1 = the whole cone, the paper; the cell on the axis always does)
      arc_fraction: 0.75
      # fraction of the cone angle, centred on the acoustic axis, that gets emptiness evidence (1 = the whole cone, the paper); the arc always spans the whole cone
      clear_fraction: 1.0
      # how far emptiness evidence reaches at the edge of the cone, as a fraction of how far it reaches on the axis (up to the arc); in between it falls with the square of the angle (1 = the whole cone, the paper)
      clear_edge: 0.5
      # how far (m) a reading without echo clears, at most max_range; 0 = up to max_range
      no_echo_range: 2.0
      # share of its surface evidence that an arc cell the map does not show occupied gets when the map shows an occupied cell where the echo gives no evidence in its cone (outside the lobe, beside the arc): the echo is the nearest surface in the cone, and that one may have sent it (1 = off, the paper)
      explained_weight: 0.5
      # seconds during which a cell on the arc of an echo takes no emptiness evidence from the other transducers (0 = off)
      echo_hold: 0.0
