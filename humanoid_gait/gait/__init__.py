"""Gait layer: reference paths, phase selection, double-support re-initialisation."""
