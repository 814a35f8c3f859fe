"""Import an OpenSim model into a model folder (`roofing-pipeline import-osim`)."""
