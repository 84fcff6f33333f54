"""``python -m drivex``: the ``drivex`` command (what ``torchrun ... -m drivex train ...`` runs)."""

from drivex.cli.main import main

if __name__ == "__main__":
    main()
