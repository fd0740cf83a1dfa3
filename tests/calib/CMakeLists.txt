# Tests of module calib.
