"""From video to 3D reference trajectory: keypoint model and kinematic fitting."""
