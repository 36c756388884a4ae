"""Visual odometry: how a roller's pose is computed from camera frames.

This package owns the whole motion estimate and nothing else. Building blocks: the presets
(`presets`: the dissertation's table 4 plus tuning extras, `PresetName`), corner detection and
Lucas-Kanade tracking with maturity (`features`), where features should appear next and how
deep to search (`predict`), heading from distant sky features and the pose filter (`heading`),
the mat edges' detection and sub-pixel traces (`matedges`), translation from ground features
and pose integration (`odometry`), the view geometry that maps undistorted pixels to the
ground and to azimuths (`geometry`), the sensor's fixed-pattern filter (`fpn`) and the robust
statistics the fits share (`robust`). The tracker's stages, each a class with its own state:
the frame check (`frame.FrameChecker`), vibration (`jitter.JitterEstimator`), the per-pair
measurements (`measure`), the mat-edge reference (`edgefix.EdgeFixer`), the motion gate and
its roller profile (`gate.MotionGate`), the keyframe re-measurement
(`keyframe.KeyframeCorrector`, on views warped by the road plane: `planewarp`) and the
revisits of earlier passes that hold the position along the lane
(`revisit.RevisitCorrector`); the per-frame driver that chains them into a pose is
`tracker.Tracker`. Frame statuses are `status.FrameStatus`. Nothing outside `vo` knows how a
pose is made; callers hand it frames and read `FrameResult`s and `Tracker.stats()`.
"""
