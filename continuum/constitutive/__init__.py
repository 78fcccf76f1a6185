"""Constitutive laws at a material point, pure NumPy (no FEniCSx): the anisotropic
hypoplastic-style law of Magnanimo & Luding (2011) in ``law`` (parameters, conventions, one
increment) and the loading paths with their material-point driver in ``path``."""
