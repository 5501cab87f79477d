"""Data in and out: bags (rosbags), drivers' messages (RosAria clouds), offline replay."""
