# Tests of module app.
