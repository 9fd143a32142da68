# Bender head rig: physical offsets of each sensor and nominal intrinsics.
# Rig frame = the D435i colour optical frame (x right, y down, z forward), metres.
# Rotation: roll/pitch/yaw in degrees about x/y/z of the rig frame, R = Rz(yaw) Ry(pitch) Rx(roll).
# Intrinsics at each sensor's native resolution; distortion is OpenCV plumb_bob [k1, k2, p1, p2, k3].
# Left to right seen from behind the robot: EVK4, D435i, DAVIS346 (dataset paper, Fig. 2).
rig: bender-head-v1
sensors:
  d435i_color:
    kind: camera
    width: 1920
    height: 1080
    K: [[1380.0, 0.0, 959.5], [0.0, 1380.0, 539.5], [0.0, 0.0, 1.0]]
    D: [0.0, 0.0, 0.0, 0.0, 0.0]
    translation_m: [0.0, 0.0, 0.0]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
  d435i_depth:
    kind: camera
    width: 1280
    height: 720
    K: [[640.0, 0.0, 639.5], [0.0, 640.0, 359.5], [0.0, 0.0, 1.0]]
    D: [0.0, 0.0, 0.0, 0.0, 0.0]
    # The depth origin (left IR imager) sits 15 mm left of the colour imager; factory calibrated.
    translation_m: [-0.015, 0.0, 0.0]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
    depth_scale_m: 0.001
    min_range_m: 0.2
    max_range_m: 8.0
  d435i_imu:
    kind: imu
    translation_m: [-0.0055, 0.0051, -0.0112]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
  davis:
    kind: camera
    width: 346
    height: 260
    K: [[255.0, 0.0, 172.5], [0.0, 255.0, 129.5], [0.0, 0.0, 1.0]]
    D: [-0.32, 0.11, 0.0, 0.0, 0.0]
    translation_m: [0.075, 0.005, -0.01]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
  davis_imu:
    kind: imu
    # The DAVIS346 IMU (MPU-6150) is mounted behind the sensor, rotated 180 deg about z.
    translation_m: [0.075, 0.005, -0.025]
    rotation_rpy_deg: [0.0, 0.0, 180.0]
  evk4:
    kind: camera
    width: 1280
    height: 720
    K: [[1000.0, 0.0, 639.5], [0.0, 1000.0, 359.5], [0.0, 0.0, 1.0]]
    D: [-0.08, 0.05, 0.0, 0.0, 0.0]
    translation_m: [-0.085, 0.0, -0.005]
    rotation_rpy_deg: [0.0, 0.0, 0.0]
