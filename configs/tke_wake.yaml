# One quaking aspen in constant 10 m/s wind with no tke in the approaching wind
# (turbulence.inflow: floor, the thesis's choice), so every bit of tke in the slices is
# made by the tree: it appears in the wake and is carried downstream (thesis Fig. 4.5).
#   treewind simulate configs/tke_wake.yaml
#   treewind slices out/tke_wake --name xz_center
# About 5 minutes on 2 cores (96 frames). SI units.

seed: 0

time:
  fps: 24
  duration: 4.0
  max_substeps: 16

domain:
  size: [32.0, 12.0, 16.0]  # m: room for the wake
  cell: 0.5
  particles_per_cell: 8
  lateral: periodic

wind:
  model: flip
  profile: {type: uniform}  # no shear, so no tke but the tree's
  event:
    - {t: 0.0, speed: 10.0}

turbulence:
  enabled: true
  inflow: floor

coupling:
  two_way: true

branches:
  twist_stiffness_ratio: 1.0

trees:
  - source: weberpenn
    species: quaking_aspen
    position: [6.0, 0.0, 0.0]
    seed: 1

output:
  dir: out/tke_wake
  exr:
    every: 12
    slices:
      xz_center: {axis: y, at: 0.0}
      crown: {axis: z, at: 8.0}
