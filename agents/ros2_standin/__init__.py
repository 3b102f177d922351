"""The stand-in NAO (``sim.ros2_standin``) as an agent a config can launch, the robot of ``nao-ros2``."""
