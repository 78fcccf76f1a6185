"""The anisotropic hypoplastic-style law of Magnanimo & Luding (2011): ``law`` (parameters,
conventions, one increment) and ``path`` (the loading paths and their material-point driver) are
pure NumPy; ``fem`` is the same law as a FEniCSx material with the plane-strain bi-axial specimen
(import it only where dolfinx is installed)."""
