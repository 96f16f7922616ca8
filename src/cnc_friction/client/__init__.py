"""Driving the machine: GraphClient, and CoreMachine / GraphMachine for the experiments."""
