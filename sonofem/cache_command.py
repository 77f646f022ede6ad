"""``sonofem cache list`` and ``sonofem cache clear``: the precomputed responses on disk.

The folder is :func:`fem.realtime.cache.cache_dir` (``$SONOFEM_CACHE_DIR``, else
``$XDG_CACHE_HOME/sonofem``, else ``~/.cache/sonofem``); it holds the exact linear probe
responses (``probe_response_*.h5``) and the reduced neo-Hookean ones
(``reduced_response_*.h5``), bounded by :func:`fem.realtime.cache.max_bytes` with the
least recently used removed first. No dolfinx import.
"""

from __future__ import annotations

import time

KINDS = {"probe_response": "linear probe response", "reduced_response": "reduced neo-Hookean"}
"""What each file name prefix holds."""


def add_parser(sub) -> None:
    """Register ``cache`` on the CLI's sub-parsers."""
    p = sub.add_parser("cache", help="list or clear the precomputed responses on disk")
    p.add_argument("action", choices=("list", "clear"),
                   help="list: the entries, most recently used first; clear: remove them all")
    p.set_defaults(func=run)


def _kind(name: str) -> str:
    for prefix, kind in KINDS.items():
        if name.startswith(prefix + "_"):
            return kind
    return "?"


def lines(folder=None) -> list[str]:
    """What ``sonofem cache list`` prints: one line per entry, then the total and the bound."""
    from fem.realtime import cache

    root = cache.cache_dir(folder)
    found = cache.entries(folder)
    out = [f"cache folder {root} (SONOFEM_CACHE_DIR overrides)"]
    total = 0
    for path in found:
        st = path.stat()
        total += st.st_size
        used = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(st.st_mtime))
        out.append(f"{st.st_size / 1e6:10.1f} MB  last used {used}  {_kind(path.name):22s}  "
                   f"{path.name}")
    out.append(f"{len(found)} entries, {total / 1e6:.1f} MB of the {cache.max_bytes() / 1e9:g} GB "
               f"bound ({cache.MAX_GB_VAR}); the least recently used go first")
    return out


def clear(folder=None) -> tuple[int, int]:
    """Remove every entry; (files removed, bytes freed)."""
    from fem.realtime import cache

    n = freed = 0
    for path in cache.entries(folder):
        size = path.stat().st_size
        try:
            path.unlink()
        except FileNotFoundError:
            continue
        n += 1
        freed += size
    return n, freed


def run(args) -> int:
    """``sonofem cache list|clear``."""
    if args.action == "list":
        print("\n".join(lines()))
        return 0
    from fem.realtime import cache

    n, freed = clear()
    print(f"removed {n} entries ({freed / 1e6:.1f} MB) from {cache.cache_dir()}")
    return 0
