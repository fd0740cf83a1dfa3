# Tests of module pipeline.
