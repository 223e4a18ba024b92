# treewind stand18: 18 quaking aspens (3 rows of 6 across the wind, 8 m apart) in a
# 12 -> 15 m/s wind on a 1.6 m FLIP grid, two-way coupled, with the tke budget: the
# thesis's stand experiment (Selino 2011, Figs. 4.1 and 4.2). The front row slows the
# air for the rows behind it, and the windward half of each crown shelters its leeward
# half. About 0.4 s per frame on 2 cores (about a minute for the 4 s, with the build):
#   treewind simulate configs/stand18.yaml -o out/stand18
#   treewind analyze out/stand18 --start 2     # sheltering across the stand
# SI units; `treewind config check configs/stand18.yaml` prints every value.

seed: 0

time:
  fps: 24
  duration: 4.0
  cfl: 1.0
  max_substeps: 4           # the wind's CFL needs 1 a frame; the implicit drag, none more

domain:
  size: [96.0, 48.0, 32.0]  # m: x downwind, y across (periodic), z up
  cell: 1.6                 # m: the thesis's stand grid
  particles_per_cell: 8
  lateral: periodic

wind:
  model: flip
  profile: {type: log, roughness_length: 0.1, reference_height: 10.0}
  event:
    - {t: 0.0, speed: 12.0}
    - {t: 1.0, speed: 15.0}

turbulence:
  enabled: true
  inflow: equilibrium       # the approaching wind carries the surface layer's tke

coupling:
  two_way: true

branches:
  twist_stiffness_ratio: 1.0  # thin twigs as stiff in twist as in bending (stable at 15 m/s)

stand:
  layout: jittered
  rows: 3
  cols: 6
  spacing: [8.0, 8.0]
  jitter: 1.0
  origin: [24.0, 0.0]        # centre of the first row
  tree: {source: weberpenn, species: quaking_aspen}

output:
  dir: out/stand18
