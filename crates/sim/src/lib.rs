//! Scenario simulator: physically based FMCW radar ADC, camera detections and ground truth
