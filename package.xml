<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cnc_friction</name>
  <!-- Must equal __version__ in src/cnc_friction/__init__.py (test/test_packaging.py checks). -->
  <version>0.1.0</version>
  <description>
    Emulation of an open CNC worktable with learned friction (quadrant glitch) compensation:
    plant, slave controller, learning supervisor and performance monitor as ROS 2 nodes.
  </description>
  <maintainer email="cnc_friction@example.com">cnc_friction developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- the report's figures (cnc-friction demo / report) -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbag2 files of the demo runs (demo option bag), without a ROS install -->
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- cnc-friction view: foxglove-sdk from PyPI (requirements.txt), no rosdep key. -->
  <!-- a Dask scheduler (experiments/executor.py): dask and distributed from PyPI
       (requirements.txt), imported only when a Dask scheduler is asked for. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websocket</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- only the tests read the YAML parameter files -->
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
