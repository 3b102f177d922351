"""A person teaching the robot by hand: demonstrations found on the robot's own senses."""
