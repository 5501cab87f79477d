<?xml version="1.0"?>
<!--
  The mapper and the avoider as managed (lifecycle) nodes, brought up by nav2's lifecycle manager.

    ros2 launch dyngrid_ros managed.launch.xml                      (then a goal on goal_pose)
    ros2 launch dyngrid_ros managed.launch.xml rule:=majority use_sim_time:=true
    ros2 launch dyngrid_ros managed.launch.xml lifecycle_manager:=false    (your own manager)

  The manager configures and then activates dyngrid_mapper and dyngrid_avoider
  (autostart:=false: it waits for its ~/manage_nodes service). Under a manager of your
  own, list them in its node_names and give it bond_timeout: 0.0: these nodes do not
  keep a bond (nav2's heartbeat). The lifecycle manager comes with nav2
  (ros-jazzy-nav2-lifecycle-manager); with lifecycle_manager:=false it is not needed.
-->
<launch>
  <arg name="rule" default="differential"
       description="the mapper's cell update rule (see mapper.launch.xml)"/>
  <arg name="mapper_params_file" default="$(find-pkg-share dyngrid_ros)/config/pioneer16.yaml"
       description="a ros__parameters file for dyngrid_mapper: the ring, the grid, the rules"/>
  <arg name="sonar_params_file" default="$(find-pkg-share dyngrid_ros)/config/sonar_default.yaml"
       description="the sonar model for dyngrid_mapper, as a whole: the shipped one, the paper's or a calibration's"/>
  <arg name="avoider_params_file" default="$(find-pkg-share dyngrid_ros)/config/avoider.yaml"
       description="a ros__parameters file for dyngrid_avoider (a fixed goal: goal: [x, y])"/>
  <arg name="use_sim_time" default="false"
       description="run the nodes and the manager on /clock"/>
  <arg name="lifecycle_manager" default="true"
       description="start nav2's lifecycle manager for the two nodes (false: a manager of your own)"/>
  <arg name="autostart" default="true"
       description="the lifecycle manager configures and activates the nodes at once"/>
  <node pkg="dyngrid_ros" exec="mapper_managed" name="dyngrid_mapper" output="screen">
    <param from="$(var mapper_params_file)"/>
    <param from="$(var sonar_params_file)"/>
    <param name="rule" value="$(var rule)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="dyngrid_ros" exec="avoider_managed" name="dyngrid_avoider" output="screen">
    <param from="$(var avoider_params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="nav2_lifecycle_manager" exec="lifecycle_manager" name="lifecycle_manager_dyngrid"
        output="screen" if="$(var lifecycle_manager)">
    <param name="node_names" value="[dyngrid_mapper, dyngrid_avoider]"/>
    <param name="autostart" value="$(var autostart)"/>
    <param name="bond_timeout" value="0.0"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
