# One quaking aspen in light constant wind (3 m/s), coupled FLIP wind, WITHOUT synthesised turbulence:
# the thesis's Fig. 4.3 comparison (aspen_light_wind.yaml: the same with it). The motion paths
# are read after the first 100 frames (the spin-up):
#   treewind simulate configs/aspen_light_wind_no_turbulence.yaml
#   treewind analyze out/aspen_light_wind_no_turbulence out/aspen_light_wind --start 4.2
# About 1.5 minutes on 2 cores. SI units.

seed: 0

time:
  fps: 24
  duration: 9.0             # s: 100 frames of spin-up, then 116 of paths
  max_substeps: 8

domain:
  size: [24.0, 12.0, 16.0]  # m
  cell: 0.5                 # m
  particles_per_cell: 8
  lateral: periodic

wind:
  model: flip
  profile: {type: log, roughness_length: 0.05, reference_height: 10.0}
  event:
    - {t: 0.0, speed: 0.0}
    - {t: 1.0, speed: 3.0}  # m/s, then constant

turbulence:
  enabled: false
  inflow: equilibrium       # the approaching wind's surface-layer tke

coupling:
  two_way: true

trees:
  - source: weberpenn
    species: quaking_aspen
    position: [6.0, 0.0, 0.0]
    seed: 1

output:
  dir: out/aspen_light_wind_no_turbulence
