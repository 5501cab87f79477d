<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dyngrid_ros</name>
  <version>0.1.0</version>
  <description>
    Dynamic local occupancy grids from a sonar ring: the probabilistic, evidence,
    fuzzy, histogramic, differential, majority and markov update rules (and nav2's
    RangeSensorLayer model as a baseline), a mapper node that
    publishes nav_msgs/OccupancyGrid, and tools to measure how fast each rule shows
    obstacles and holes.
  </description>
  <maintainer email="dyngrid-ros@example.com">dyngrid_ros developers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>std_srvs</depend>
  <depend>std_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>builtin_interfaces</depend>
  <depend>rosgraph_msgs</depend>
  <!-- setup.py compiles the kernels ahead of time with numba.pycc, Python's headers and
       the C compiler (Ubuntu's build-essential, which ros-dev-tools brings); a compile
       that fails fails the build, and DYNGRID_KERNELS=jit builds without them (the
       kernels then run with numba's JIT). -->
  <build_depend>python3-numba</build_depend>
  <build_depend>python3-dev</build_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- ros2 launch, for the launch files (launch/*.launch.xml; the nodes do not need it). -->
  <exec_depend>ros2launch</exec_depend>
  <!-- The nodes need only the above (test/test_dependencies.py holds them to it). The
       dyngrid tools also need rosbags and matplotlib, and their tests mcap: rosbags and
       mcap have no Ubuntu package, and rosdep's pip keys cannot install beside Ubuntu's
       Python (PEP 668), so the tools' dependencies come into a venv (README, "On a
       machine with ROS 2"; setup.py's extras "tools" and "test"). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
