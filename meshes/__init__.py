"""GEARS housing geometry sources: the built-in housings as geometry builders (functions that
build their parts in a gmsh model they are handed; the grinder housing of docs/grinder.md),
which housing.step_writer writes as STEP files, so that their modes come through the same
CAD path as a user's file. Nothing here imports gmsh or the rest of GEARS."""
