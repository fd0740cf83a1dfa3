# Tests of module capture.
