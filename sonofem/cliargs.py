"""argparse pieces shared by :mod:`sonofem.cli` and :mod:`sonofem.scatterers_command`."""

from __future__ import annotations

import argparse
import sys


class DeprecatedForce(argparse.Action):
    """``--force``: the old name of ``--overwrite`` (it collides with the scene's Force)."""

    def __call__(self, parser, namespace, values, option_string=None):
        """Set ``overwrite`` and warn; a value after ``--force`` is a usage error."""
        if values is not None:
            parser.error(f"--force {values}: --force is the deprecated name of --overwrite, "
                         "not the probe force; set Force in the scene, or sweep forces with "
                         "--forces A:B:STEP")
        print("sonofem: warning: --force is deprecated (it reads like the probe's Force): "
              "use --overwrite", file=sys.stderr)
        namespace.overwrite = True
