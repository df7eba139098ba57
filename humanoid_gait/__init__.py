"""humanoid_gait: 3-D humanoid gait simulation with optimal predictive control (Özyurt, 2005)."""
__version__ = "0.1.0"
