"""What a production run leaves behind: the test record, the raw data, the calibration file, the report and a
row in the results database. Nothing here moves a device."""
