"""The browser command of `hemofmu`: `web NAME... --out DIR` writes the static page."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_web(args: argparse.Namespace) -> int:
    """Build (or take from the cache) one WebAssembly module per netlist and write the page."""
    from hemofmu.web.site import write_site

    out = Path(args.out)
    modules = write_site(args.scenarios, out)
    print(f"wrote {out}/index.html with {len(modules)} module(s): "
          f"{', '.join(p.stem for p in modules)}; serve the folder with any static server, "
          f"e.g. python -m http.server -d {out}")
    return 0


def add_web_commands(sub: argparse._SubParsersAction) -> None:
    """Register `hemofmu web` on the top-level parser's subcommands."""
    web = sub.add_parser("web", help="the model in a browser: WebAssembly modules and a static "
                         "page (needs Emscripten's emcc)")
    web.add_argument("scenarios", nargs="*", metavar="NAME",
                     help="scenarios on the page (default: every scenario)")
    web.add_argument("--out", required=True, help="the folder to write the page into")
    web.set_defaults(func=cmd_web)
