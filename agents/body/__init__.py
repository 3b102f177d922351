"""The robot's body: the simulated NAO, its motors and senses, on the bus."""
