"""``fieldnav vision``: the vision service, or ``fieldnav vision calibrate`` for calibration."""
from __future__ import annotations


def main(argv: list[str]) -> int:
    if argv and argv[0] == "calibrate":
        from fieldnav.services.vision.tools.calibrate import main as calibrate_main
        return calibrate_main(argv[1:])
    from fieldnav.services.vision.service import main as service_main
    return service_main(argv)
