//! The camera pose implied by a calibration, for `foxglove.FrameTransform`.
//!
//! A cartesian calibration maps image points to the radar ground plane: `g ~ G·(u, v, 1)` with
//! `g = (x, y, 1)`, radar frame x right, y forward, z up. Its inverse is the plane's projection
//! `H = G⁻¹ ~ K·[r1 r2 t]` (Zhang's plane homography), so with the camera intrinsics `K` the
//! pose follows: `[r1 r2 t] = s·λ·K⁻¹H`, `λ = 2 / (|K⁻¹h1| + |K⁻¹h2|)`, the sign `s` such that
//! a ground point seen at the bottom centre of the image lies in front of the camera, `r3 = r1
//! × r2`, the rotation made orthonormal (Gram–Schmidt). The camera is the optical frame (x
//! right, y down, z forward); its pose in the radar frame is `(−Rᵀt, Rᵀ)`.
//!
//! A calibration that is not a plane projection (polar mode, a homography estimated from
//! too few or noisy pairs) gives a pose only as good as the homography; polar calibrations and
//! singular or degenerate matrices give none.

/// A camera pose in the radar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Camera centre in the radar frame (m).
    pub translation: [f64; 3],
    /// Orientation of the camera's optical frame in the radar frame, quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

type M3 = [[f64; 3]; 3];

fn rows(h: &[f64; 9]) -> M3 {
    [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], h[8]]]
}

fn inverse(m: &M3) -> Option<M3> {
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let adj = [
        [c(1, 1, 2, 2), -c(0, 1, 2, 2), c(0, 1, 1, 2)],
        [-c(1, 0, 2, 2), c(0, 0, 2, 2), -c(0, 0, 1, 2)],
        [c(1, 0, 2, 1), -c(0, 0, 2, 1), c(0, 0, 1, 1)],
    ];
    let det = m[0][0] * adj[0][0] + m[0][1] * adj[1][0] + m[0][2] * adj[2][0];
    if !det.is_finite() || det.abs() < 1e-300 {
        return None;
    }
    let mut out = adj;
    for r in &mut out {
        for v in r {
            *v /= det;
        }
    }
    Some(out)
}

fn mul(m: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|x| x * s)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Quaternion `[x, y, z, w]` of a rotation matrix (rows), Shepperd's method.
fn quaternion(r: &M3) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
            0.25 * s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[2][1] - r[1][2]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
            (r[0][2] - r[2][0]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
            (r[1][0] - r[0][1]) / s,
        ]
    };
    let n = (q.iter().map(|x| x * x).sum::<f64>()).sqrt();
    q.map(|x| x / n)
}

/// The camera pose implied by the target-from-image homography `target_from_image` (row
/// major, cartesian ground plane) for intrinsics `[fx, fy, cx, cy]` (px) and an image
/// `image_height_px` rows tall. `None` when the matrix is singular or degenerate.
pub fn camera_pose(
    target_from_image: &[f64; 9],
    [fx, fy, cx, cy]: [f64; 4],
    image_height_px: f64,
) -> Option<CameraPose> {
    if !(fx > 0.0 && fy > 0.0 && target_from_image.iter().all(|v| v.is_finite())) {
        return None;
    }
    let g = rows(target_from_image);
    let h = inverse(&g)?;
    let k_inv: M3 = [
        [1.0 / fx, 0.0, -cx / fx],
        [0.0, 1.0 / fy, -cy / fy],
        [0.0, 0.0, 1.0],
    ];
    let col = |j: usize| mul(&k_inv, [h[0][j], h[1][j], h[2][j]]);
    let (m1, m2, m3) = (col(0), col(1), col(2));
    let lambda = 2.0 / (norm(m1) + norm(m2));
    if !lambda.is_finite() {
        return None;
    }
    // A ground point the camera sees (bottom centre of the image) must have positive depth.
    let seen = mul(&g, [cx, (image_height_px - 1.0).max(cy + 1.0), 1.0]);
    if !(seen[2].is_finite() && seen[2].abs() > 1e-12) {
        return None;
    }
    let (x, y) = (seen[0] / seen[2], seen[1] / seen[2]);
    let depth = lambda * (m1[2] * x + m2[2] * y + m3[2]);
    let s = if depth < 0.0 { -lambda } else { lambda };
    let (r1, r2, t) = (scale(m1, s), scale(m2, s), scale(m3, s));
    let n1 = norm(r1);
    let r1 = scale(r1, 1.0 / n1);
    let r2o = [0, 1, 2].map(|i| r2[i] - dot(r1, r2) * r1[i]);
    let n2 = norm(r2o);
    if !(n1 > 1e-12 && n2 > 1e-12) {
        return None;
    }
    let r2 = scale(r2o, 1.0 / n2);
    let r3 = cross(r1, r2);
    // R (radar → camera: X_c = R·X_r + t) has columns r1, r2, r3; the camera's orientation in
    // the radar frame is Rᵀ, whose rows they are.
    let rt: M3 = [r1, r2, r3];
    let centre = scale(mul(&rt, t), -1.0);
    let pose = CameraPose {
        translation: centre,
        rotation: quaternion(&rt),
    };
    pose.translation
        .iter()
        .chain(&pose.rotation)
        .all(|v| v.is_finite())
        .then_some(pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The homography of a camera at `centre` looking along the radar's +y, pitched by
    /// `pitch_deg` (negative: down) and yawed by `yaw_deg` (positive: right).
    fn homography(
        centre: [f64; 3],
        pitch_deg: f64,
        yaw_deg: f64,
        k: [f64; 4],
        scale_by: f64,
    ) -> [f64; 9] {
        let (p, y) = (pitch_deg.to_radians(), yaw_deg.to_radians());
        // Camera axes in the radar frame.
        let z = [y.sin() * p.cos(), y.cos() * p.cos(), p.sin()];
        let x = [y.cos(), -y.sin(), 0.0];
        let yv = cross(z, x);
        let r: M3 = [x, yv, z]; // rows: radar → camera
        let t = scale(mul(&r, centre), -1.0);
        let kk: M3 = [[k[0], 0.0, k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]];
        let cols = [[r[0][0], r[1][0], r[2][0]], [r[0][1], r[1][1], r[2][1]], t];
        let kc = cols.map(|c| mul(&kk, c));
        let h: M3 = [0, 1, 2].map(|i| [kc[0][i], kc[1][i], kc[2][i]]);
        let g = inverse(&h).unwrap();
        let mut out = [0.0; 9];
        for i in 0..9 {
            out[i] = g[i / 3][i % 3] * scale_by;
        }
        out
    }

    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let u = [q[0], q[1], q[2]];
        let w = q[3];
        let uv = cross(u, v);
        let uuv = cross(u, uv);
        [0, 1, 2].map(|i| v[i] + 2.0 * (w * uv[i] + uuv[i]))
    }

    #[test]
    fn recovers_the_pose_a_homography_was_made_from() {
        let k = [545.0, 545.0, 315.0, 250.0];
        for (centre, pitch, yaw, s) in [
            ([0.0, 0.0, 1.635], -5.0, 0.0, 1.0),
            ([0.3, -0.2, 2.5], -12.0, 8.0, -3.7),
            ([-1.0, 0.5, 4.0], -20.0, -15.0, 1e-3),
        ] {
            let g = homography(centre, pitch, yaw, k, s);
            let pose = camera_pose(&g, k, 480.0).expect("a pose");
            for i in 0..3 {
                assert!(
                    (pose.translation[i] - centre[i]).abs() < 1e-6,
                    "{pose:?} vs {centre:?}"
                );
            }
            // The optical axis (camera z) points where the camera looks.
            let z = rotate(pose.rotation, [0.0, 0.0, 1.0]);
            let (p, y) = (f64::to_radians(pitch), f64::to_radians(yaw));
            let want = [y.sin() * p.cos(), y.cos() * p.cos(), p.sin()];
            for i in 0..3 {
                assert!((z[i] - want[i]).abs() < 1e-6, "{z:?} vs {want:?}");
            }
            // Image rows go down: camera y points to the ground.
            assert!(rotate(pose.rotation, [0.0, 1.0, 0.0])[2] < 0.0);
        }
    }

    #[test]
    fn singular_or_invalid_input_gives_none() {
        let k = [545.0, 545.0, 315.0, 250.0];
        assert_eq!(camera_pose(&[0.0; 9], k, 480.0), None);
        let mut g = homography([0.0, 0.0, 1.6], -5.0, 0.0, k, 1.0);
        assert!(camera_pose(&g, [0.0, 545.0, 315.0, 250.0], 480.0).is_none());
        g[4] = f64::NAN;
        assert!(camera_pose(&g, k, 480.0).is_none());
    }
}
