"""Rendering: a log replayed on its model to video or frames."""
