"""``fjr cache info|clear``: the compile cache."""

from __future__ import annotations

import argparse

from fjr_mujoco.cli.common import EXIT_OK


def add_parser(sub) -> None:
    c = sub.add_parser("cache", help="show or empty the compile cache", description=(
        "The compiled loop's generated modules, numba's compiled code and the set-up values (bound designs, link "
        "modes) live in FJR_CACHE_DIR (default ~/.cache/fjr_mujoco). 'info' shows what is there; 'clear' removes "
        "it (the next run compiles and designs again)."))
    c.add_argument("action", choices=("info", "clear"), help="info or clear")


def cmd(a: argparse.Namespace) -> int:
    from fjr_mujoco.compiled.codegen import cache_info, clear_cache
    from fjr_mujoco.memo import SUBFOLDER as SETUP
    if a.action == "clear":
        freed = clear_cache()
        print(f"cleared the compile cache {cache_info()['folder']} ({freed / 1e6:.1f} MB)")
        return EXIT_OK
    info = cache_info()
    print(f"compile cache: {info['folder']}" + ("" if info["exists"] else " (not created yet)"))
    for sub, row in info["subfolders"].items():
        if row["values"] or sub == SETUP:
            print(f"  {sub:10s} {row['values']:4d} set-up values (bound designs, link modes), "
                  f"{row['bytes'] / 1e6:7.1f} MB")
            continue
        print(f"  {sub:10s} {row['modules']:4d} generated modules ({row['damaged']} damaged), "
              f"{row['numba_files']:4d} numba files, {row['bytes'] / 1e6:7.1f} MB")
    return EXIT_OK
