"""Recursive kinematics, Newton-Euler assembly and solves, loop closure, ground wrenches."""
