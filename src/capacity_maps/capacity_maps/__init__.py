"""Capacity maps of the dual-arm cell: where the pair can carry M kg over a grid of object poses (on Dask),
operator paths inside that region and base placements (``ros2 run capacity_maps capacity_map``).

Modules, each importing only those above it:

- :mod:`capacity_maps.grid`: the vocabulary (strategies, axes, :class:`~capacity_maps.grid.MapGrid`, the map
  config and its checks, the queries of a map dataset); imports no other module of the package.
- :mod:`capacity_maps._map_kernels`: the compiled (numba) kernel of a grid line.
- :mod:`capacity_maps.map_collisions`: arm-against-arm collisions at the settled configurations (coal).
- :mod:`capacity_maps.map_cell`: the cell (:class:`~capacity_maps.map_cell.CellModel`) and one line of the map
  (:func:`~capacity_maps.map_cell.map_line`, and its slow oracle).
- :mod:`capacity_maps.map_io`: the map as an ``xarray.Dataset`` and its NetCDF file.
- :mod:`capacity_maps.engine`: the Dask engine (:func:`~capacity_maps.engine.compute_map`).
- :mod:`capacity_maps.placement`, :mod:`capacity_maps.map_paths`, :mod:`capacity_maps.map_plots`: base
  placement, operator paths inside the carriable region, figures.
- :mod:`capacity_maps.cli`: the ``capacity_map`` command line.
"""
