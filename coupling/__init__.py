"""The bridge between particles (``dem``) and fields (``continuum``), and the user-facing
pipelines: the ``grainbridge`` command (``coupling.cli``), demos and comparisons."""
