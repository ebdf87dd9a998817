"""Independent references for the tests: written from the paper's definitions, never from
the package's kernels (nothing here imports :mod:`obscurance.methods`)."""
