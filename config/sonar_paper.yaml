# The paper's sonar model (dynamic-gridmaps paper, SPEC section 5): uniform evidence
# (|o| = 1 in the whole cone), a one-cell arc centred on the range, emptiness in the
# whole cone up to the range (a reading without echo clears up to max_range), and none
# of the extras (no explained-echo weight, no echo hold). Only the sonar model: the rule
# and everything else stay as set elsewhere (the defaults, or an earlier --params-file).
# Use with: ros2 run dyngrid_ros mapper --ros-args --params-file config/sonar_paper.yaml
#       or: dyngrid process BAG --out OUT --params-file config/sonar_paper.yaml
/**/dyngrid_mapper:
  ros__parameters:
    sonar:
      # width w (m) of the band of surface evidence around the range; 0 = one cell, max(resolution, 0.05) (the paper)
      arc_width: 0.0
      # full cone angle (rad) used instead of the message's; 0 = from the message
      field_of_view: 0.0
      # a reading at or beyond max_range (or +inf) clears the cone up to max_range; false drops it
      clear_on_max_reading: true
      # cells touched: the whole cone, or only those on the acoustic axis (Borenstein)
      beam: 'cone'
      # uniform: |o| = 1 in the whole cone (the paper); tapered: |o| falls off with the angle from the axis and with range
      evidence_profile: 'uniform'
      # share of the arc width that lies beyond the range (0.5 = centred on it, the paper): the echo is the nearest surface in the cone, so the obstacle is at the range or behind it
      arc_behind: 0.5
      # fraction of the cone angle, centred on the acoustic axis, that gets surface evidence on the arc (1 = the whole cone, the paper; the cell on the axis always does)
      arc_fraction: 1.0
      # fraction of the cone angle, centred on the acoustic axis, that gets emptiness evidence (1 = the whole cone, the paper); the arc always spans the whole cone
      clear_fraction: 1.0
      # how far emptiness evidence reaches at the edge of the cone, as a fraction of how far it reaches on the axis (up to the arc); in between it falls with the square of the angle (1 = the whole cone, the paper)
      clear_edge: 1.0
      # how far (m) a reading without echo clears, at most max_range; 0 = up to max_range
      no_echo_range: 0.0
      # share of its surface evidence that an arc cell the map does not show occupied gets when the map shows an occupied cell where the echo gives no evidence in its cone (outside the lobe, beside the arc): the echo is the nearest surface in the cone, and that one may have sent it (1 = off, the paper)
      explained_weight: 1.0
      # seconds during which a cell on the arc of an echo takes no emptiness evidence from the other transducers (0 = off)
      echo_hold: 0.0
