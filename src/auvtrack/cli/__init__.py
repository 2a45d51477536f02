"""The ``auvtrack`` command: a thin shell over the library."""
