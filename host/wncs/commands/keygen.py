"""``wncs keygen``: a new key for one pair of boards (the authenticated link, :mod:`wncs.firmware.linkauth`)."""

from __future__ import annotations

__all__ = ["register", "run", "DESCRIPTION"]

DESCRIPTION = ("Write a new random key for one controller/plant pair (16 bytes from the operating system, mode "
               "0600). Build both boards with it: gen-firmware --key FILE. An existing file is kept unless --force.")


def register(sub):
    p = sub.add_parser("keygen", help="write a new key for a pair of boards (authenticated link)", description=DESCRIPTION)
    p.add_argument("-o", "--output", required=True, metavar="pair.key", help="key file to write")
    p.add_argument("--force", action="store_true", help="replace an existing key file (boards built with the old key "
                                                          "stop talking to boards built with the new one)")
    p.set_defaults(func=run)


def run(args) -> int:
    """``wncs keygen``."""
    from wncs.firmware.linkauth import generate_key, key_id, write_key

    key = generate_key()
    path = write_key(args.output, key, force=args.force)
    print(f"wrote {path} (key id {key_id(key)}, mode 0600): build both boards with it (gen-firmware --key {path})")
    return 0
