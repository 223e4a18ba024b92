"""treewind: trees in wind, after Selino 2011 (*Coherent Turbulence*, BYU MSc thesis).

A coarse FLIP wind simulation two-way coupled with trees on its grid (drag points along
the segments, sampled and spread by one adjoint stencil), a k-epsilon
turbulent-kinetic-energy budget split into aeolian (particle) and arboreal (segment)
parts, and a spectral noise texture scaled by sqrt(k) for the sub-grid gusts. See
DESIGN.md in the shared folder and README.md for the picture.
"""

__version__ = "0.1.0"
