"""Stage 4, the gaze (to come, issue "the virtual binocular rig"): the reason the head is built.

Takes in a design's model (the cameras at the URDF's ``left_camera_optical`` and
``right_camera_optical`` frames, by forward kinematics), the tuned servo models (their static
error) and injected assembly errors. Gives out rendered views of textured scenes, the paper's
camera-pose and servo-zero calibration (Sec. 4), interest points by frequency-tuned saliency
and template matching (Sec. 5.2), cooperative gaze (Sec. 5.3), and the gaze error the
envelope's ``gaze_error`` requirement holds to its limit. Empty so far: nothing here is used.
"""
