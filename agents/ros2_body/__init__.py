"""The robot's body as a real NAO over ROS 2 (naoqi_driver2 on rmw_zenoh): where the simulated body stands."""
