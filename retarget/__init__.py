"""Keypoint fitting of MANO grasps to the Shadow hand (see issue: Shadow hand + retargeter)."""
