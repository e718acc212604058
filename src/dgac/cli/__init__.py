"""The ``dgac`` command line."""
