"""Every fixed fact of the cell, in one place (robot frame = world frame, REP 103).

Values come from ../shared/DESIGN.md (the paper and its public simulator). Units are
metres and radians unless a name says otherwise.
"""

from __future__ import annotations

import math

# --- physics -------------------------------------------------------------------------
TIME_STEP_S = 1.0 / 240.0
GRAVITY_MPS2 = 9.81
SOLVER_ITERATIONS = 50
# Contacts are tracked from this distance on (PyBullet's default is 0.02 m). It must be
# below PARCEL_COLUMN_GAP_M, or the columns' contacts join them into one island.
CONTACT_BREAKING_M = 0.003

# --- robot (KR 70 R2100 class, our own URDF in assets/kr70.urdf) ---------------------
JOINT_LOWER_RAD = (-3.2289, -3.0543, -2.0943, -3.1416, -2.1817, -6.109)
JOINT_UPPER_RAD = (3.2289, 1.0472, 2.8798, 3.1416, 2.1817, 6.109)
# The out-of-camera pose in joints (elbow up, tool down; KUKA convention: A2 = -90 deg
# is the upper arm upright). The arm starts every episode here: the design notes' home
# vector (pi/2, 0, 0, 0, pi, 0) puts A5 at pi, outside A5's range of +-2.1817.
REST_JOINTS_RAD = (-1.2341, -1.0435, 2.1912, 0.0, 0.4231, -1.2341)
JOINT_MAX_SPEED_RADPS = (3.0, 3.0, 3.0, 5.0, 5.0, 6.0)
JOINT_MAX_FORCE_NM = (20000.0, 20000.0, 15000.0, 3000.0, 3000.0, 2000.0)

# --- parcels ---------------------------------------------------------------------------
PARCEL_EDGE_M = 0.25
PARCEL_MASS_KG = 3.0
PARCEL_COLUMN_GAP_M = 0.004  # collision boxes are this much narrower in y (see world.py)
WALL_ROWS = 7  # along z
WALL_COLS = 6  # along y
N_PARCELS = WALL_ROWS * WALL_COLS
WALL_FRONT_X_M = 1.77
WALL_FIRST_COL_Y_M = 0.58  # columns run from +0.58 to -0.67
PARCEL_BASE_RGB = (156, 117, 95)
PARCEL_SHADE_RANGE = (0.5, 1.5)
WALL_OFFSET_MAX_M = 0.02  # seeded offset of the whole wall in x and y
PARCEL_DEPTH_JITTER_M = 0.01  # seeded per-parcel offset in x (keeps faces in contact)

# --- poses: (position, Euler XYZ orientation) ------------------------------------------
DROP_POSE = ((0.35, -1.0, 1.5), (0.0, math.pi / 2, 0.0))
OUT_OF_CAMERA_POSE = ((0.35, -1.0, 0.5), (0.0, math.pi / 2, 0.0))
SIDE_PICK_EULER = (0.0, 0.0, 0.0)
TOP_PICK_EULER = (0.0, math.pi / 2, 0.0)

# Safety workspace for pick points, checked before the robot moves.
WORKSPACE_MIN_M = (0.5, -1.0, 0.14)
WORKSPACE_MAX_M = (2.5, 1.0, 2.5)

# --- primitive waypoints ---------------------------------------------------------------
PRE_PICK_DISTANCE_M = 0.5
APPROACH_OVERSHOOT_M = 0.10  # guarded approach goes this far past the point, then gives up
SIDE_POST_PICK_OFFSET_M = (-1.0, -0.15, 0.1)
TOP_POST_PICK_OFFSET_M = (-1.0, -0.15, 1.0)
LIFT_Z_M = 1.5
# side_top mode: points below this height are picked from the top. The comparison
# allows MODE_Z_TOLERANCE_M so that the top face of the second row (0.50 m) is "below".
TOP_PICK_BELOW_Z_M = 0.5
MODE_Z_TOLERANCE_M = 0.01
MODES = ("side", "side_top")

# --- conveyor --------------------------------------------------------------------------
CONVEYOR_CENTER_M = (0.35, -1.6, 0.075)
CONVEYOR_HALF_EXTENTS_M = (0.35, 0.9, 0.075)  # top surface at z = 0.15

# --- suction ---------------------------------------------------------------------------
SUCTION_MAX_FORCE_N = 5000.0
DROP_DISTANCE_M = 0.05  # held parcel this far from its grip pose = lost

# --- camera (full frame, OpenCV pinhole convention) ------------------------------------
FULL_HEIGHT_PX = 720
FULL_WIDTH_PX = 1280
FX_PX = 639.2
FY_PX = 639.2
CX_PX = 640.53
CY_PX = 335.89
CAMERA_POSITION_M = (-0.205, 0.859, 1.764)
CAMERA_EULER = (1.155, 3.156, -5.154)  # as pybullet.getQuaternionFromEuler reads it
DEPTH_NEAR_M = 0.6
DEPTH_FAR_M = 6.0
CROP_ROWS_PX = (75, 599)
CROP_COLS_PX = (350, 845)
DEFAULT_OBS_SIZE_PX = 160
MIN_OBS_SIZE_PX, MAX_OBS_SIZE_PX = 16, 1024  # the observation sides a camera renders and every node accepts

# --- episode and task reward -----------------------------------------------------------
ATTEMPTS_PER_EPISODE = 42
ACCURACY_WEIGHT = 2.0  # f = 1 - w * accuracy_error on success
