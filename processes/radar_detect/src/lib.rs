//! Radar detection on the RA map (CFAR or RadarYOLO) with RAD-crop features
