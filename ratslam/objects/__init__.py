"""Active object recognition (paper 004): teaching, RFCH hypotheses, zoom planning,
SIFT verification and triangulation.

Pure numpy / scipy / opencv; images are ``uint8`` RGB arrays of shape (H, W, 3).
"""

from ratslam.objects.models import ObjectModel, load_model, save_model
from ratslam.objects.rfch import RFCHConfig, Codebook, VoteMatrix
from ratslam.objects.teaching import TeachingConfig, Segmentation, segment_object, teach_object
from ratslam.objects.triangulate import BearingObservation, Triangulation, triangulate
from ratslam.objects.verify import VerifyConfig, Verification, verify
from ratslam.objects.zoom import ZoomConfig, ZoomView, greedy_cover, exact_cover, plan_zoom_views

__all__ = [
    "ObjectModel", "load_model", "save_model",
    "RFCHConfig", "Codebook", "VoteMatrix",
    "TeachingConfig", "Segmentation", "segment_object", "teach_object",
    "BearingObservation", "Triangulation", "triangulate",
    "VerifyConfig", "Verification", "verify",
    "ZoomConfig", "ZoomView", "greedy_cover", "exact_cover", "plan_zoom_views",
]
