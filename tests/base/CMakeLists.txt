# Tests of module base.
