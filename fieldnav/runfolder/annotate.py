"""The controller's view drawn on a camera frame (thesis 3.3.5, figure 3.17).

Figure 3.17 shows "actual and the resulting reference orientation of robot,
reference wheel velocities ... graphically as well as numerically on the image.
Numeric values V, VL, VR show the linear, left and right wheel reference
velocities of the robot in mm/sec; G, O, and TetaRef show the reference
orientations from the DTG, OA and the resulting orientation after the behavior
arbitration layer respectively."

Drawn here, on top of the frame:
- the robot's heading (arrow from its centre);
- the reference orientations theta_DTG (G), theta_OA (O) and theta_ref (TetaRef),
  each an arrow at heading + angle: the controller works in the robot's local polar
  frame (thesis 2.3.1), so its angles are heading changes, CCW positive;
- the sensor range, a half-disc ahead of the robot, or the planner's sector
  (thesis 2.3.1, figure 2.2; 3.3.3, figure 3.14);
- the obstacle's representative point that the controller used (closest point or
  most critical pie point, thesis 3.3.3 and figure 3.18), in field millimetres;
- a text block with V, VL, VR (mm/s), G, O, TetaRef (degrees) and the weights.
Arrow colours match the text colours, so the text block doubles as a legend.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.messages import ControllerTrace
from fieldnav.runfolder.field_to_image import DRAW_SHIFT, FieldToImage, fixed_length, fixed_point
from fieldnav.runfolder.text_box import TextLine, draw_text_block, text_block_size

# BGR colours, saturated enough to read on the light grey floor (the white halo
# under each arrow separates them from dark robot patches and red obstacles).
HEADING_BGR = (20, 20, 20)
THETA_REF_BGR = (30, 170, 30)
THETA_DTG_BGR = (230, 120, 20)
THETA_OA_BGR = (0, 130, 255)
OBSTACLE_POINT_BGR = (200, 0, 200)
SENSOR_RANGE_BGR = (110, 80, 30)
HALO_BGR = (255, 255, 255)
# Brighter variants of the same hues for text on the dark panel.
TEXT_BGR = (235, 235, 235)
TEXT_THETA_REF_BGR = (90, 230, 90)
TEXT_THETA_DTG_BGR = (255, 180, 90)
TEXT_THETA_OA_BGR = (60, 170, 255)
TEXT_WARNING_BGR = (80, 80, 255)

HEADING_ARROW_PX = 45     # arrow lengths on screen, independent of the scale
THETA_REF_ARROW_PX = 70
LAYER_ARROW_PX = 55       # theta_DTG and theta_OA
ARROW_TIP_PX = 9
ARROW_THICKNESS_PX = 2
HALO_EXTRA_PX = 2         # the halo is this much thicker than the arrow
OBSTACLE_POINT_RADIUS_PX = 4
TEXT_ORIGIN_PX = (6, 6)   # the text block's corner, away from the image edges

# The planner's defaults (fieldnav/data/controller.toml); pass its actual parameters.


def _arrow(image: np.ndarray, start: tuple[float, float], angle_rad: float, length_px: float,
           color_bgr: tuple[int, int, int]) -> None:
    du, dv = FieldToImage.direction(angle_rad)
    tip = (start[0] + du * length_px, start[1] + dv * length_px)
    tip_ratio = ARROW_TIP_PX / length_px
    p, q = fixed_point(*start), fixed_point(*tip)
    cv2.arrowedLine(image, p, q, HALO_BGR, ARROW_THICKNESS_PX + HALO_EXTRA_PX, cv2.LINE_AA,
                    DRAW_SHIFT, tip_ratio)
    cv2.arrowedLine(image, p, q, color_bgr, ARROW_THICKNESS_PX, cv2.LINE_AA, DRAW_SHIFT, tip_ratio)


def _sensor_range(image: np.ndarray, centre: tuple[float, float], heading_rad: float,
                  radius_px: float, half_angle_rad: float) -> None:
    """The sector ahead of the robot: an arc over heading ± half angle and its two radii
    (with the thesis's 90° the radii make the half-disc's diameter)."""
    c = fixed_point(*centre)
    r = fixed_length(radius_px)
    mid = FieldToImage.image_angle_deg(heading_rad)
    half_deg = math.degrees(half_angle_rad)
    cv2.ellipse(image, c, (r, r), 0.0, mid - half_deg, mid + half_deg, SENSOR_RANGE_BGR, 1,
                cv2.LINE_AA, DRAW_SHIFT)
    for side in (1.0, -1.0):
        du, dv = FieldToImage.direction(heading_rad + side * half_angle_rad)
        edge = fixed_point(centre[0] + du * radius_px, centre[1] + dv * radius_px)
        cv2.line(image, c, edge, SENSOR_RANGE_BGR, 1, cv2.LINE_AA, DRAW_SHIFT)


def _obstacle_point(image: np.ndarray, point: tuple[float, float],
                    robot: tuple[float, float] | None) -> None:
    if robot is not None:
        cv2.line(image, fixed_point(*robot), fixed_point(*point), OBSTACLE_POINT_BGR, 1,
                 cv2.LINE_AA, DRAW_SHIFT)
    c = fixed_point(*point)
    cv2.circle(image, c, fixed_length(OBSTACLE_POINT_RADIUS_PX + 1.5), HALO_BGR, -1, cv2.LINE_AA,
               DRAW_SHIFT)
    cv2.circle(image, c, fixed_length(OBSTACLE_POINT_RADIUS_PX), OBSTACLE_POINT_BGR, -1,
               cv2.LINE_AA, DRAW_SHIFT)


def _degrees(angle_rad: float) -> str:
    return f"{math.degrees(angle_rad):+.1f} deg" if math.isfinite(angle_rad) else "--"


def _mm_s(speed: float) -> str:
    return f"{speed:+.1f} mm/s" if math.isfinite(speed) else "--"


def _text_lines(t_s: float | None, pose_seen: bool, trace: ControllerTrace | None) -> list[TextLine]:
    lines = []
    if t_s is not None:
        lines.append(TextLine("t", TEXT_BGR, f"{t_s:.2f} s"))
    if not pose_seen:
        lines.append(TextLine("robot not seen", TEXT_WARNING_BGR))
    if trace is None:
        lines.append(TextLine("no controller output", TEXT_WARNING_BGR))
        return lines
    lines += [
        TextLine("V", TEXT_BGR, _mm_s(trace.v_mm_s)),
        TextLine("VL", TEXT_BGR, _mm_s(trace.vl_mm_s)),
        TextLine("VR", TEXT_BGR, _mm_s(trace.vr_mm_s)),
        TextLine("G (theta_DTG)", TEXT_THETA_DTG_BGR, _degrees(trace.theta_dtg_rad)),
        TextLine("O (theta_OA)", TEXT_THETA_OA_BGR, _degrees(trace.theta_oa_rad)),
        TextLine("TetaRef", TEXT_THETA_REF_BGR, _degrees(trace.theta_ref_rad)),
        TextLine("weights OA / GTr", TEXT_BGR, f"{trace.weight_oa:.2f} / {trace.weight_gtr:.2f}"),
    ]
    if math.isfinite(trace.obs_dist_mm):
        lines.append(TextLine("obstacle", TEXT_BGR, f"{trace.obs_dist_mm:.0f} mm"))
    return lines


def draw_controller_overlay(image: np.ndarray, mapping: FieldToImage,
                            pose: tuple[float, float, float] | None,
                            trace: ControllerTrace | None, *, t_s: float | None = None,
                            sensor_range_mm: float | None = None,
                            sensor_half_angle_rad: float | None = None) -> np.ndarray:
    """Draw figure 3.17's overlay on a BGR uint8 image in place and return it.

    pose is (x_mm, y_mm, theta_rad) in the field frame, or None when the robot was
    not seen; then only the text block (and the obstacle point, if any) is drawn.
    The sensor's half-disc is drawn when its range and half-angle are given (the
    controller's parameters: the caller knows which ones were in force).
    """
    robot_px = None
    if pose is not None and all(math.isfinite(v) for v in pose):
        x_mm, y_mm, heading = pose
        robot_px = mapping.pixel(x_mm, y_mm)
        if sensor_range_mm is not None and sensor_half_angle_rad is not None:
            _sensor_range(image, robot_px, heading, mapping.length_px(sensor_range_mm), sensor_half_angle_rad)
    if trace is not None and trace.obs_point_mm is not None and len(trace.obs_point_mm) >= 2:
        ox, oy = trace.obs_point_mm[0], trace.obs_point_mm[1]
        if math.isfinite(ox) and math.isfinite(oy):
            _obstacle_point(image, mapping.pixel(ox, oy), robot_px)
    if robot_px is not None:
        heading = pose[2]
        if trace is not None:
            # Drawn first to last by importance: theta_ref ends on top.
            for angle, length, colour in ((trace.theta_dtg_rad, LAYER_ARROW_PX, THETA_DTG_BGR),
                                          (trace.theta_oa_rad, LAYER_ARROW_PX, THETA_OA_BGR),
                                          (trace.theta_ref_rad, THETA_REF_ARROW_PX, THETA_REF_BGR)):
                if math.isfinite(angle):
                    _arrow(image, robot_px, heading + angle, length, colour)
        _arrow(image, robot_px, heading, HEADING_ARROW_PX, HEADING_BGR)
    lines = _text_lines(t_s, robot_px is not None, trace)
    keep_clear_mm = ROBOT_RADIUS_MM if sensor_range_mm is None else sensor_range_mm
    draw_text_block(image, lines, _text_origin(image, lines, robot_px, mapping.length_px(keep_clear_mm)))
    return image


def _text_origin(image: np.ndarray, lines: list[TextLine], robot_px: tuple[float, float] | None,
                 keep_clear_px: float) -> tuple[int, int]:
    """Top-left corner, or top-right when the robot's sensor range would be under the block."""
    width, height = text_block_size(lines)
    left, top = TEXT_ORIGIN_PX
    if robot_px is None:
        return left, top
    u, v = robot_px
    covered = u - keep_clear_px < left + width and v - keep_clear_px < top + height
    return (image.shape[1] - width - left, top) if covered else (left, top)
