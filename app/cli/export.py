"""`contour-teach export`: a path-document file or a stored program as JSON, CSV or V+ (stdout or --out)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

_PROGRAM_ID = re.compile(r"[0-9a-f]{32}")


def _fail(message: str) -> int:
    print(f"contour-teach export: error: {message}", file=sys.stderr)
    return 2


def _export(args: argparse.Namespace) -> int:
    from app.store.documents import DocumentError, parse_document
    from app.store.downloads import render

    source = Path(args.source)
    if source.is_file():
        try:
            doc = parse_document(source.read_bytes())
        except DocumentError as exc:
            return _fail(f"{source}: {exc}")
        name = source.stem
    elif _PROGRAM_ID.fullmatch(args.source):
        from app.settings import Settings
        from app.store.database import DB_FILE, ProgramNotFound, Store

        settings = Settings(**({"data_dir": args.data_dir} if args.data_dir is not None else {}))
        if settings.database_url is None and not (settings.data_dir / DB_FILE).is_file():
            return _fail(f"no program store in {settings.data_dir.resolve()}; give --data-dir (the server's) "
                         "or set CONTOUR_TEACH_DATABASE_URL")
        store = Store.open(settings.data_dir, settings.database_url)
        try:
            program = store.get(args.source)
        except ProgramNotFound as exc:
            return _fail(f"{exc} in {settings.database_url or settings.data_dir.resolve()}")
        finally:
            store.close()
        doc, name = program.document, program.name
    else:
        return _fail(f"{args.source!r} is neither a file nor a program id (32 hex digits, from GET /api/programs)")
    download = render(doc, args.format, name)
    if args.out is None:
        sys.stdout.write(download.text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(download.text)
        print(f"wrote {args.out} ({args.format}, {len(doc['knots'])} knots)", file=sys.stderr)
    return 0


def add_export_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="write a taught path as JSON, CSV or a V+ program",
        description="Export a path document (a file from `contour-teach teach --out`, or a JSON download) "
                    "or a program stored by the web app (its id) as JSON, CSV (units in the header) or V+.")
    p.add_argument("source", metavar="PATH_OR_PROGRAM_ID", help="a path-document JSON file, or a stored program's id")
    p.add_argument("--format", required=True, choices=["json", "csv", "vplus"], help="output format")
    p.add_argument("--out", type=Path, default=None, help="file to write (default: standard output)")
    p.add_argument("--data-dir", type=Path, default=None,
                   help="the web app's data directory holding contour-teach.db (default ./data or CONTOUR_TEACH_DATA_DIR)")
    p.set_defaults(func=_export)
