"""Import of OpenSim models."""
