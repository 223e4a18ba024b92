# One quaking aspen in a light, steady 3 m/s wind with synthesised turbulence (the
# setting of the thesis's Fig. 4.3), driven by the one-way prescribed wind (fast: no
# FLIP box; see aspen_light_wind.yaml for the coupled run):
# the event speed times the log-law profile, plus the spectral noise scaled by a
# constant tke, U = u + alpha sqrt(k) V [Selino 2011, §3.2].
#   treewind simulate configs/aspen_light_wind_prescribed.yaml
# `treewind config check` prints every value, defaults included.
# Units are SI throughout.

seed: 0                     # the one seed of the run; same config + seed = same output

time:
  fps: 24                   # output frames per second
  duration: 4.0             # s (or give `frames:` instead)
  max_substeps: 8           # substeps per frame: 20 a period of the first mode, up to this

domain:                     # the box of the FLIP wind (used by wind.model: flip)
  size: [24.0, 12.0, 16.0]  # m: x downwind, y lateral, z up
  cell: 0.5                 # m; 0.25-0.5 for one tree, about 1.6 for a stand

wind:
  model: prescribed         # prescribed (one way) | flip (the coupled FLIP wind)
  profile:
    type: log               # log | power | uniform
    roughness_length: 0.05  # m, z0: short grass
    reference_height: 10.0  # m, where the event speeds below apply
  event:                    # piecewise-linear mean speed at the reference height
    - {t: 0.0, speed: 0.0}
    - {t: 1.0, speed: 3.0}  # m/s: light wind, ramped up over a second
  prescribed_tke: 0.3       # m^2/s^2: turbulent kinetic energy scaling the noise

turbulence:
  alpha: 0.8165             # noise gain; sqrt(2/3) gives variance 2k/3 per axis

noise:                      # the spectral texture V [Selino 2011, eq. 3.9, App. A]
  size: 512
  min_freq: 1.6             # Hz; the mean wind carries lower frequencies
  max_freq: 7.0             # Hz; at most fps/2
  kappa: 1.0                # m
  mean_wind: 1.0            # m/s

trees:
  - source: weberpenn
    species: quaking_aspen  # a Weber & Penn 1995 preset (or `file:` an Arbaro XML)
    position: [6.0, 0.0, 0.0]
    seed: 1

branches:
  model: articulated        # articulated (Quigley et al. 2017) | independent (thesis)
  damping_ratio: 0.1        # of each tree's first sway mode

output:
  dir: out/aspen_light_wind_prescribed
  # cache/ (npz per frame), gltf/stand.glb (the animated, skinned tree) and
  # usd/stand.usdc (branch curves and tips) are written by default; the EXR slices of
  # the wind are written for the planes named here (`treewind slices out/aspen_light_wind_prescribed` renders
  # them as PNGs).
  exr:
    every: 12               # frames
    slices:
      xz_center: {axis: y, at: 0.0}  # the vertical plane along the wind through the tree
