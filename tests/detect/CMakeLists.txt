# Tests of module detect.
