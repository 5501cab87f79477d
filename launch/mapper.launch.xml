<?xml version="1.0"?>
<!--
  The mapper node with the parameters of a Pioneer 3-DX ring (config/pioneer16.yaml).

    ros2 launch dyngrid_ros mapper.launch.xml
    ros2 launch dyngrid_ros mapper.launch.xml rule:=majority
    ros2 launch dyngrid_ros mapper.launch.xml params_file:=my_robot.yaml rule:=markov
    ros2 launch dyngrid_ros mapper.launch.xml use_sim_time:=true    (a bag played with clock)

  rule is given after the file, so it wins over the file's rule.
-->
<launch>
  <arg name="rule" default="differential"
       description="cell update rule: probabilistic, evidence, fuzzy, histogramic, differential, majority, markov or nav2 (wins over the file's)"/>
  <arg name="params_file" default="$(find-pkg-share dyngrid_ros)/config/pioneer16.yaml"
       description="a ros__parameters file for dyngrid_mapper: the ring, the grid, the rules"/>
  <arg name="use_sim_time" default="false"
       description="run on /clock (true when playing a bag with its clock)"/>
  <node pkg="dyngrid_ros" exec="mapper" name="dyngrid_mapper" output="screen">
    <param from="$(var params_file)"/>
    <param name="rule" value="$(var rule)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
