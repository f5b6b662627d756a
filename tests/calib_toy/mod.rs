//! A toy scene of the calibrator tests that need no simulator: three walkers in front of a
//! pinhole camera at the radar origin (image (u, v) = (320 + 500 x / y, 240 + 750 / y), a
//! 640 × 480 image), one radar and one camera detection list per 30 Hz frame.

use shm_types::{CameraDetection, CameraDetections, ObjectClass, RadarDetection, RadarDetections};

/// Fills `r` and `c` with frame `k` of the scene (both stamped at the same time).
pub fn walkers_frame(k: u64, r: &mut RadarDetections, c: &mut CameraDetections) {
    let t = k * 33_333_333;
    let ts = t as f32 * 1e-9;
    r.clear();
    c.clear();
    r.frame.t_capture_ns = t;
    c.frame.t_capture_ns = t;
    c.image_width = 640;
    c.image_height = 480;
    for (i, (x0, y0, vx, vy)) in [
        (-3.0f32, 6.0f32, 0.8f32, 0.3f32),
        (1.0, 12.0, -0.5, 0.9),
        (4.0, 18.0, 0.2, -1.2),
    ]
    .into_iter()
    .enumerate()
    {
        let (x, y) = (x0 + vx * (ts % 4.0), y0 + vy * (ts % 4.0));
        let range = x.hypot(y);
        r.push(RadarDetection {
            range_m: range,
            azimuth_rad: x.atan2(y),
            x_m: x,
            y_m: y,
            velocity_mps: (x * vx + y * vy) / range,
            snr_db: 20.0 + i as f32,
            ..RadarDetection::ZERO
        });
        let (u, v, h) = (320.0 + 500.0 * x / y, 240.0 + 750.0 / y, 850.0 / y);
        c.push(CameraDetection::from_box(
            ObjectClass::Person,
            0.9,
            [u - 0.2 * h, v - h, u + 0.2 * h, v],
        ));
    }
}
