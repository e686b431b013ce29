"""The scene builder: MJCF from models/ for a Scenario (the object, its supports, N robots
welded to it), and the physics' calibration."""
