"""Closed loop, integrators, engine and labelled results."""
