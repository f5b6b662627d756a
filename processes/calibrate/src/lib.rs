//! Online targetless radar-camera calibration from common features
