"""Topology files: which processes run on which host, which robots, keys and rates (see README)."""
