//! Radar, camera and fusion multi-object trackers
