"""``python -m sonofem ...``: the ``sonofem`` command (``mpirun -n N python -m sonofem ...``)."""

import sys

from sonofem.cli import main

if __name__ == "__main__":
    sys.exit(main())
