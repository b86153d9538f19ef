"""COBRA-PPM: causal Bayesian reasoning for robot block stacking.

This top-level package stays light: importing it (or ``cobra_ppm.v1``, an alias of
the client distribution's generated wire code) loads no torch, pyro or pybullet. The
reasoning core is ``cobra_ppm.core``; the service is ``cobra_ppm.server``.
"""

__version__ = "0.1.0"
