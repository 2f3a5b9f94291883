"""Camera calibration harness: board spec, image discovery, the calibration pipeline and its file formats."""
