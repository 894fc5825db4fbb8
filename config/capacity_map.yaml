# capacity_map: where the dual-arm pair of config/sim.yaml can carry M kg, and where its bases should
# stand. Read by capacity_maps.capacity_map (`ros2 run capacity_maps capacity_map --help`);
# every value can be overridden on the command line. Units: m, rad, kg.
#
# A grid axis is {min, max, step} (both ends included when on the step) or {values: [...]}.
# Object poses are level (roll = pitch = 0, as the pair's controllers keep the load); yaw is about
# the world z axis. x, y, z: the object's centre of mass in the world frame.

grid:
  x: {min: 0.25, max: 0.75, step: 0.025}
  y: {min: -0.35, max: 0.35, step: 0.025}
  z: {min: 0.0, max: 0.5, step: 0.025}
  yaw: {min: -0.4, max: 0.4, step: 0.2}

mass: 12.0                              # kg: the contour of the slices, the isosurface, paths, placement
strategies: [constant, adaptive, optimal]   # constant (0.5), adaptive (the lambda rule), optimal (wrench LP)

# Dask tasks: the grid is walked in lines along x, in snake order through y, z and yaw, so the IK
# is warm-started from a neighbouring pose; a task is a run of whole lines of at most this many
# poses (fewer, larger tasks: less Dask overhead; enough of them to keep every worker busy).
block_poses: 4000

# Collisions between the two arms at their settled configurations (capacity_maps.map_collisions:
# every collision geometry of the URDF's arm against every one of the other arm, bases included;
# no floor: the sim has none). Poses where they touch are kept in the map (collision_free = false)
# but left out of the carriable region, the paths and the placement volumes.
# `--no-collisions` sets check to false.
collisions:
  check: true
  margin: 0.0            # m: shapes closer than this count as touching

# Figures: heat-map slices at these heights and yaws (nearest grid values) and the isosurface at this yaw.
slices:
  z: [0.1, 0.25, 0.4]
  yaw: [0.0]
isosurface_yaw: 0.0

# --paths N: seeded random operator paths inside the region where `strategy` carries the mass with
# `margin` kg to spare at every point of the path (the segments are checked against the map).
paths:
  strategy: adaptive
  margin: 1.0            # kg
  poses: 3               # poses per path
  hold: 1.0              # s each pose is held
  move: 3.5              # s per move between poses (minimum jerk)
  first_hold: 0.6        # s the first pose is held (the settled start)
  seed: 0                # first seed; path k uses seed + k
  max_draws: 2000        # candidate poses per path before giving up

# --placement: the workspace volume where the mass can be carried, over base separations (distance
# between the two bases, symmetric about their current midpoint, along their current axis) and base
# yaws (each base turned by this angle toward the other: + toes in). A grid position counts when
# the strategy carries the mass at every yaw of the placement grid at reachable poses where the arms
# do not touch (`collisions` above); it stands for one voxel. Collisions of the arms with the
# carried object are not checked: run the best placement in the sim.
placement:
  separation: {min: 0.5, max: 1.4, step: 0.1}
  base_yaw: {min: -0.6, max: 0.6, step: 0.2}
  strategies: [constant, adaptive]
  grid:
    x: {min: 0.2, max: 0.8, step: 0.05}
    y: {min: -0.4, max: 0.4, step: 0.05}
    z: {min: 0.0, max: 0.5, step: 0.05}
    yaw: {values: [0.0]}
