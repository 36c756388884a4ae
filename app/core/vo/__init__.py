"""Visual odometry: how a roller's pose is computed from camera frames.

This package owns the whole motion estimate and nothing else: corner detection and
Lucas-Kanade tracking with maturity (`features`), heading from distant sky features and from
the hot mat edges (`heading`), translation from ground features (`odometry`), the view geometry
that maps undistorted pixels to the ground and to azimuths (`geometry`), the sensor's
fixed-pattern filter (`fpn`), the robust statistics the fits share (`robust`), and the per-frame
driver that chains them into a pose (`tracker`). Nothing outside `vo` knows how a pose is made;
callers hand it frames and read `FrameResult`s.
"""
