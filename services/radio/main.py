"""``fieldnav radio``: the radio service, or ``fieldnav radio encode`` to print one frame."""
from __future__ import annotations


def main(argv: list[str]) -> int:
    if argv and argv[0] == "encode":
        from fieldnav.services.radio.cli import main as encode_main
        return encode_main(argv[1:])
    from fieldnav.services.radio.service import main as service_main
    return service_main(argv)
