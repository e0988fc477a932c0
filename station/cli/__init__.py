"""The ``pickstation`` command line: ``main`` in :mod:`station.cli.main`, one module per command."""
