<?xml version="1.0"?>
<!--
  The map and its consumer: the mapper feeds local_map to the avoider, which drives cmd_vel.

    ros2 launch dyngrid_ros mapper_avoider.launch.xml          (then a goal on goal_pose)
    ros2 launch dyngrid_ros mapper_avoider.launch.xml rule:=majority use_sim_time:=true
-->
<launch>
  <arg name="rule" default="differential"
       description="the mapper's cell update rule (see mapper.launch.xml)"/>
  <arg name="mapper_params_file" default="$(find-pkg-share dyngrid_ros)/config/pioneer16.yaml"
       description="a ros__parameters file for dyngrid_mapper"/>
  <arg name="sonar_params_file" default="$(find-pkg-share dyngrid_ros)/config/sonar_default.yaml"
       description="the mapper's sonar model, as a whole (see mapper.launch.xml)"/>
  <arg name="avoider_params_file" default="$(find-pkg-share dyngrid_ros)/config/avoider.yaml"
       description="a ros__parameters file for dyngrid_avoider (a fixed goal: goal: [x, y])"/>
  <arg name="use_sim_time" default="false"
       description="run both nodes on /clock"/>
  <include file="$(find-pkg-share dyngrid_ros)/launch/mapper.launch.xml">
    <arg name="rule" value="$(var rule)"/>
    <arg name="params_file" value="$(var mapper_params_file)"/>
    <arg name="sonar_params_file" value="$(var sonar_params_file)"/>
    <arg name="use_sim_time" value="$(var use_sim_time)"/>
  </include>
  <include file="$(find-pkg-share dyngrid_ros)/launch/avoider.launch.xml">
    <arg name="params_file" value="$(var avoider_params_file)"/>
    <arg name="use_sim_time" value="$(var use_sim_time)"/>
  </include>
</launch>
