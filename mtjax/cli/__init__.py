"""The command line: Hydra configs to typed params, the run directory, a study's outputs."""
