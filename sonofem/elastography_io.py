"""Deprecated: the old name of :mod:`sonofem.io.elastography` (the sequence writers moved there).

``from sonofem import elastography_io`` still works and gives the same functions, with one
:class:`DeprecationWarning` per process; import :mod:`sonofem.io.elastography` instead. This
alias is removed in sonofem 0.2.0.
"""

import warnings

from sonofem.io.elastography import (
    strain_range,
    versions,
    write_sequence,
    write_sequence_gif,
    write_sequence_h5,
    write_strain_pngs,
)

__all__ = ["strain_range", "versions", "write_sequence", "write_sequence_gif",
           "write_sequence_h5", "write_strain_pngs"]

warnings.warn("sonofem.elastography_io is deprecated and removed in sonofem 0.2.0: import "
              "sonofem.io.elastography (the same names)", DeprecationWarning, stacklevel=2)
