<?xml version="1.0"?>
<!--
  The mapper node with the parameters of a Pioneer 3-DX ring (config/pioneer16.yaml).

    ros2 launch dyngrid_ros mapper.launch.xml
    ros2 launch dyngrid_ros mapper.launch.xml rule:=majority
    ros2 launch dyngrid_ros mapper.launch.xml params_file:=my_robot.yaml rule:=markov
    ros2 launch dyngrid_ros mapper.launch.xml use_sim_time:=true    (a bag played with clock)
    ros2 launch dyngrid_ros mapper.launch.xml sonar_params_file:=my_calibration.yaml

  The sonar model comes after the robot's file, as a whole, and rule after both, so that
  it wins over the files' rule. managed.launch.xml runs it under nav2's lifecycle manager.
-->
<launch>
  <arg name="rule" default="differential"
       description="cell update rule: probabilistic, evidence, fuzzy, histogramic, differential, majority, markov or nav2 (wins over the file's)"/>
  <arg name="params_file" default="$(find-pkg-share dyngrid_ros)/config/pioneer16.yaml"
       description="a ros__parameters file for dyngrid_mapper: the ring, the grid, the rules"/>
  <arg name="sonar_params_file" default="$(find-pkg-share dyngrid_ros)/config/sonar_default.yaml"
       description="the sonar model, as a whole: the shipped one, the paper's or a calibration's"/>
  <arg name="use_sim_time" default="false"
       description="run on /clock (true when playing a bag with its clock)"/>
  <node pkg="dyngrid_ros" exec="mapper" name="dyngrid_mapper" output="screen">
    <param from="$(var params_file)"/>
    <param from="$(var sonar_params_file)"/>
    <param name="rule" value="$(var rule)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
