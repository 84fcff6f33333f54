"""The ``drivex`` command line. Each command lives in its own module of this package."""
