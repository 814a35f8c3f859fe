"""OpenSim documents: .osim models (versions 3 and 4), their functions, tool setups.

Reading only: the Pinocchio tree of an imported model and its scaling live in model/
(osim_tree, osim_scaling), the import command in osim_import/."""
