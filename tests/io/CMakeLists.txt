# Tests of module io.
