%YAML 1.2
---
homography: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0.0018829249316021617, 1.4753033700067085e-17,
       -0.30126798905634594, 0., -0.00042151630195354494,
       0.95353485912278713, 0., 0.00064517801319413008,
       -0.0021752863425983484 ]
image_width: 320
image_height: 240
horizon_row: 3.3716064374683179
sky_row: 12
ground_row: 103
mode: geometric
height_m: 2.7999999999999998
tilt_deg: 13.134022306396322
distance_m: 12.
calibration_file: "c.yaml"
camera_name: test
created: "2026-12-15T20:45:00"
