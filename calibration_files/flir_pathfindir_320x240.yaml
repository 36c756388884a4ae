%YAML 1.2
---
image_width: 320
image_height: 240
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 492.42936594804058, 0., 160., 0., 499.8359724108501, 120., 0.,
       0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
avg_reprojection_error: -1.
camera_name: FLIR PathFindIR (nominal)
note: "Nominal model from the data-sheet field of view (36 x 27 deg); calibrate your own camera for best accuracy."
