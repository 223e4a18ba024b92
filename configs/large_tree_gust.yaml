# One large tree (a California black oak, about 15 m) in a gust rising from 10 to
# 18 m/s over 160 frames: the thesis's Fig. 4.4. The crown slows the air inside it, the
# pressure builds up on its windward side and the flow curls around the crown; the
# slices show it:
#   treewind simulate configs/large_tree_gust.yaml
#   treewind slices out/large_tree_gust
# About 3 minutes on 2 cores (160 frames). SI units.

seed: 0

time:
  fps: 24
  frames: 160
  max_substeps: 8           # the wind's CFL needs 3 a frame at the gust

domain:
  size: [48.0, 24.0, 28.0]  # m
  cell: 0.8                 # m
  particles_per_cell: 8
  lateral: periodic

wind:
  model: flip
  profile: {type: log, roughness_length: 0.1, reference_height: 10.0}
  event:
    - {t: 0.0, speed: 10.0}
    - {t: 6.67, speed: 18.0}  # m/s at the end of the 160 frames

turbulence:
  enabled: true

coupling:
  two_way: true

branches:
  twist_stiffness_ratio: 1.0  # thin twigs as stiff in twist as in bending (18 m/s)

trees:
  - source: weberpenn
    species: ca_black_oak
    position: [14.0, 0.0, 0.0]
    seed: 3

output:
  dir: out/large_tree_gust
  exr:
    every: 8
    slices:
      xz_center: {axis: y, at: 0.0}   # along the wind through the trunk
      crown: {axis: z, at: 8.0}       # across the crown
