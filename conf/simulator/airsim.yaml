# EmbodiedCity / AirSim over msgpack-rpc (plugins/airsim; every option: docs/airsim.md).
# avos simulator=airsim dataset=cityavos_605 simulator.host=192.0.2.10 simulator.port=41451
name: airsim
host: 127.0.0.1
port: 41451
vehicle_name: ""
camera: "0"
depth_camera: ""
segmentation_camera: ""
external_camera: false
api: auto
rgb_compress: true
raw_bgr: true
max_depth: 100.0
flip_yz: false
scene_frame: auto
scenes: {}
yaw_units: auto
yaw_units_by_file: {}
collisions: ignore
collision_wait_s: 1.0
pause_physics: false
settle_s: 0.05
visibility: auto
target_objects: {}
target_objects_file: ""
target_segmentation_id: 255
segmentation_palette: ""
background_rgb: [0, 0, 0]
reset_segmentation_ids: true
min_target_pixels: 20
occlusion_tolerance: 2.0
timeout_s: 10.0
connect_timeout_s: 3.0
segmentation_timeout_s: 120.0
reconnect_attempts: 3
reconnect_backoff_s: 1.0
check_connection: true
