"""Drill programs: correct them from measured normals, study their reachability, export them."""
