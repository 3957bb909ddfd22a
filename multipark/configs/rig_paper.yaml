# The paper-scale camera rig: four equidistant fisheye cameras (190°) as on production cars, mounted on
# the default vehicle (wheelbase 2.80 m, overhangs 0.96 / 0.93 m, width 1.94 m; multipark/vehicle.py).
# Paper-scale images (960 × 640 each, about 2.5 million rays per sample); the CPU default is
# rig_default.yaml (160 × 96). Format and frames: multipark/camera/rig.py (DESIGN.md §2, camera rig).
# Vehicle frame: rear-axle centre on the ground, x forward, y left, z up [m]; rpy [rad]:
# pitch > 0 looks down, yaw turns the camera to the left (π/2: left, π: backwards).
# Each camera sits just outside the body (front bumper at x = 3.76 m, rear at x = -0.93 m, sides at
# y = ±0.97 m), so that the ego body can be drawn into the images.
version: 1
cameras:
  - name: front            # front grille
    model: fisheye_equidistant
    width: 960
    height: 640
    fx: 288.0
    fy: 288.0
    cx: 479.5
    cy: 319.5
    fov_deg: 190.0
    position: [3.78, 0.0, 0.60]
    rpy: [0.0, 0.35, 0.0]
  - name: rear             # above the licence plate
    model: fisheye_equidistant
    width: 960
    height: 640
    fx: 288.0
    fy: 288.0
    cx: 479.5
    cy: 319.5
    fov_deg: 190.0
    position: [-0.95, 0.0, 0.95]
    rpy: [0.0, 0.45, 3.14159265]
  - name: left             # under the left mirror
    model: fisheye_equidistant
    width: 960
    height: 640
    fx: 288.0
    fy: 288.0
    cx: 479.5
    cy: 319.5
    fov_deg: 190.0
    position: [2.10, 1.03, 1.00]
    rpy: [0.0, 0.87, 1.57079633]
  - name: right            # under the right mirror
    model: fisheye_equidistant
    width: 960
    height: 640
    fx: 288.0
    fy: 288.0
    cx: 479.5
    cy: 319.5
    fov_deg: 190.0
    position: [2.10, -1.03, 1.00]
    rpy: [0.0, 0.87, -1.57079633]
