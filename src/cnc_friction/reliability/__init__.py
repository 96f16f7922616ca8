"""The reliability scenarios (faults, refusals, soak) and their harness."""
