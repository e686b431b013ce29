"""Geometry: the objects' outlines and where robots grip them (below the configuration and the
builder)."""
