"""Stage 4, the gaze: the reason the head is built (Sec. 4-5 and 6.2.2-6.2.4 of the paper).

Takes in a design's model (its cameras at the URDF's ``left_camera_optical`` and
``right_camera_optical`` frames, by Pinocchio forward kinematics), the shipped servo gains (the
servos' static error, through :mod:`headdesign.servo.simulate`) and injected assembly errors.
Gives out rendered views of textured scenes (:mod:`.scene`), the camera-pose and servo-zero
calibration (:mod:`.calibrate`), interest points by frequency-tuned saliency and template
matching (:mod:`.interest`), cooperative gaze (:mod:`.cooperative`), the gaze study
(:mod:`.study`, ``kind = "gaze"``), the same calibration from real images with a manifest
of their joint angles (:mod:`.images`, ``kind = "calibration_images"``), and the sources a real
head's frames come from (:mod:`.sources`: a device, a stream URL, a video or a folder).
"""

from .camera import Intrinsics
from .rig import CameraError, Rig, RigErrors, rot_zyx, zyx_angles
from .images import ImageCalibrationResult, ImageManifest, calibrate_from_images, load_image_manifest
from .servo_drive import ServoDrive
from .study import GazeStudy, GazeStudyResult, load_gaze_study, run_gaze_study

__all__ = ["CameraError", "GazeStudy", "GazeStudyResult", "ImageCalibrationResult", "ImageManifest", "Intrinsics", "Rig", "RigErrors",
           "ServoDrive", "calibrate_from_images", "load_gaze_study", "load_image_manifest", "rot_zyx", "run_gaze_study", "zyx_angles"]
