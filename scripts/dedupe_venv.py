#!/usr/bin/env python3
"""Hard-link byte-identical shared libraries and executables of a virtual environment.

Wheels cannot hold symbolic links, and auditwheel copies each vendored library into every
wheel that needs it: the ROS 2 wheels bring one copy of OpenSSL, tinyxml2 and LTTng per
wheel, and ``libfastrtps.so``, ``.so.2.14`` and ``.so.2.14.5`` as three files.  This script
replaces each further copy of an identical ELF file (same size, same SHA-256) by a hard
link to the first one: the same bytes under the same paths, stored once.  Only ELF files
are linked (libraries and programs, which nothing edits in place); a file system without
hard links leaves the copies as they are.  ``make venv`` / ``make demo`` run it after the
installation; it prints the space it saved.

    .venv/bin/python scripts/dedupe_venv.py .venv [--dry-run]
"""

import argparse
import collections
import hashlib
import os
from pathlib import Path
import sys

ELF_MAGIC = b'\x7fELF'
#: Smaller files are not worth a link.
MIN_BYTES = 4096


def _is_elf(path: Path) -> bool:
    with open(path, 'rb') as stream:
        return stream.read(4) == ELF_MAGIC


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def identical_groups(root: Path) -> list:
    """Return the lists of paths under ``root`` whose ELF files have the same bytes."""
    by_size = collections.defaultdict(list)
    for folder, _, files in os.walk(root):
        for name in files:
            path = Path(folder) / name
            if path.is_symlink() or not path.is_file():
                continue
            size = path.stat().st_size
            if size >= MIN_BYTES and _is_elf(path):
                by_size[size].append(path)
    groups = []
    for paths in by_size.values():
        if len(paths) < 2:
            continue
        by_hash = collections.defaultdict(list)
        for path in sorted(paths):
            by_hash[_sha256(path)].append(path)
        groups.extend(same for same in by_hash.values() if len(same) > 1)
    return groups


def dedupe(root: Path, dry_run: bool = False) -> int:
    """Hard-link every further copy to the first of its group; returns the bytes saved."""
    saved = 0
    for first, *copies in identical_groups(root):
        kept = first.stat()
        for copy in copies:
            info = copy.stat()
            if (info.st_dev, info.st_ino) == (kept.st_dev, kept.st_ino):
                continue                    # already one file
            if (info.st_mode, info.st_uid, info.st_gid) != (kept.st_mode, kept.st_uid,
                                                            kept.st_gid):
                continue                    # a link has one mode and owner for all paths
            if not dry_run:
                temporary = copy.with_name(copy.name + '.dedupe-tmp')
                try:
                    os.link(first, temporary)
                except OSError:             # no hard links here (or another device)
                    continue
                os.replace(temporary, copy)  # atomic: the path always exists
            saved += info.st_size
    return saved


def main() -> int:
    """Link the copies under the given environment and print the space saved."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('venv', type=Path, help='the virtual environment (e.g. .venv)')
    parser.add_argument('--dry-run', action='store_true', help='only report what it would save')
    args = parser.parse_args()
    if not (args.venv / 'pyvenv.cfg').is_file():
        print('dedupe_venv: {} is not a virtual environment'.format(args.venv),
              file=sys.stderr)
        return 2
    saved = dedupe(args.venv, args.dry_run)
    print('dedupe_venv: {} {:.1f} MB of identical libraries in {}'.format(
        'would link' if args.dry_run else 'linked', saved / 1e6, args.venv))
    return 0


if __name__ == '__main__':
    sys.exit(main())
