<?xml version="1.0"?>
<!--
  The avoider node (VFH+ on local_map) with the parameters of a Pioneer 3-DX (config/avoider.yaml).

    ros2 launch dyngrid_ros avoider.launch.xml                 (then a goal on goal_pose)
    ros2 launch dyngrid_ros avoider.launch.xml params_file:=my_avoider.yaml

  A fixed goal goes in the parameters file (goal: [x, y]); cmd_vel_stamped:=true
  publishes geometry_msgs/TwistStamped on cmd_vel instead of Twist.
-->
<launch>
  <arg name="params_file" default="$(find-pkg-share dyngrid_ros)/config/avoider.yaml"
       description="a ros__parameters file for dyngrid_avoider (a fixed goal: goal: [x, y])"/>
  <arg name="cmd_vel_stamped" default="false"
       description="publish geometry_msgs/TwistStamped on cmd_vel instead of Twist"/>
  <arg name="use_sim_time" default="false"
       description="run on /clock (true in simulation)"/>
  <node pkg="dyngrid_ros" exec="avoider" name="dyngrid_avoider" output="screen">
    <param from="$(var params_file)"/>
    <param name="cmd_vel_stamped" value="$(var cmd_vel_stamped)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
