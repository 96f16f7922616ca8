"""Experiments on the emulated machine: the calibration against Table 3 and the paper's runs."""
