"""Capacity maps of the dual-arm cell: where the pair can carry M kg over a grid of object poses (on Dask),
operator paths inside that region and base placements."""
