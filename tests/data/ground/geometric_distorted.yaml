%YAML 1.2
---
homography: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0.0018875087079478412, -4.1817157979645427e-19,
       -0.30200139327165454, 0., -0.0002908960612881136,
       0.95292899061510539, 0., 0.00065594480270387146,
       -0.026784692158596284 ]
image_width: 320
image_height: 240
horizon_row: 40.833759255637133
sky_row: 33
ground_row: 139
mode: geometric
height_m: 2.7999999999999998
tilt_deg: 9.
distance_m: 17.678504241090121
calibration_file: ""
camera_name: ""
horizon_raw_rows: !!opencv-matrix
   rows: 1
   cols: 2
   dt: d
   data: [ 41.363873657535265, 43.453404436597594 ]
created: "2026-12-15T20:45:00"
