"""Robot cells, sensor heads and URDFs shipped with drillnormal (data only)."""
