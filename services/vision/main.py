"""``fieldnav vision``: the vision service, ``fieldnav vision calibrate`` for calibration, or
``fieldnav vision set CLASS.FIELD=VALUE ...`` to change thresholds live."""
from __future__ import annotations


def set_main(argv: list[str]) -> int:
    """Ask vision for a threshold change on ``params/vision`` and print its answer."""
    from fieldnav.core.control import set_command
    return set_command(argv, service="vision", topic="vision_params",
                       example="goal.hue_min=10 obstacle.sat_min=120 area.min_goal_px=60")


def main(argv: list[str]) -> int:
    if argv and argv[0] == "calibrate":
        from fieldnav.services.vision.tools.calibrate import main as calibrate_main
        return calibrate_main(argv[1:])
    if argv and argv[0] == "set":
        return set_main(argv[1:])
    from fieldnav.services.vision.service import main as service_main
    return service_main(argv)
