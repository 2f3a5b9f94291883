# The golden unit: the unit's true parameters as drawn by the IMU spec and the seed, no fault of its own (the same
# numbers as a run without a profile). A station passes it.
name: golden
description: the unit as drawn by its spec and seed, no overrides
base: drawn
