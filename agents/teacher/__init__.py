"""The teacher: plays a schedule of demonstrations into the robot by kinesthetic guidance."""
