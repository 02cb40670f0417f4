"""Stage 9, the ``shapeflow`` command line: one module per command group."""
