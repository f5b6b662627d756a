//! The gate maths of [`crate::Tracker`]: which (track, measurement) pairs may be associated and
//! at what cost.
//!
//! A pair is allowed ([`pair_cost`]) when
//! 1. the measurement lies within `gate.distance_m` of the track's predicted position and, with the
//!    category check, its class is compatible with the track's;
//! 2. the object centre it implies ([`centre_of`]: a radar measurement is pushed back by the
//!    class's `priors.radar_depth_m`) is statistically compatible with the prediction
//!    ([`position_chi2`] ≤ `gate.chi2`, for measurements with Doppler; the innovation covariance
//!    is widened for the object's outline, its extent and a change of sensor);
//! 3. its Doppler agrees with the radial velocity the track predicts there
//!    ([`doppler_mismatch`], `gate.doppler_sigma`), unless the position alone confirms it.
//!
//! The cost of an allowed pair is the distance plus `gate.doppler_cost_m_per_mps` × |Δvr|. The update
//! ([`crate::tracker`]) uses the same centre and outline covariance.

use crate::TrackConfig;
use crate::kalman::Kalman;
use crate::tracker::{Measurement, Slot};
use nalgebra::{Matrix2, Vector2};
use shm_types::{ObjectClass, Track};

/// Cost of associating track `s` with measurement `m` (m), or `None` when a gate forbids the
/// pair (see the [module docs](self)).
pub(crate) fn pair_cost(s: &Slot, m: &Measurement, cfg: &TrackConfig) -> Option<f32> {
    let p = s.kf.position();
    let d = ((p.x - m.x).powi(2) + (p.y - m.y).powi(2)).sqrt();
    let ok = d <= cfg.gate.distance_m as f64
        && (!cfg.gate.category_check || s.class.compatible(m.class))
        && d.is_finite();
    if !ok {
        return None;
    }
    // A walker does not close at car speed (`gate.person_max_radial_mps`).
    let person_max = cfg.gate.person_max_radial_mps as f64;
    if person_max > 0.0 && s.class == ObjectClass::Person && m.vr_mps.abs() > person_max {
        return None;
    }
    let chi2 = position_chi2(s, m, cfg);
    if !(cfg.gate.chi2 <= 0.0 || !m.vr_mps.is_finite() || chi2 <= cfg.gate.chi2 as f64) {
        return None;
    }
    let dv = doppler_mismatch(s, m, cfg, chi2)?;
    Some((d + cfg.gate.doppler_cost_m_per_mps as f64 * dv) as f32)
}

/// Squared Mahalanobis distance of `m`'s object centre (`centre_of`, the position the update
/// uses) to the track's predicted position (`gate.chi2`). The innovation covariance is widened
/// for the spread of an extended object's scatterers: by its class's radar outline
/// (`outline_cov`), isotropically up to half the object's extent (the larger of the track's and
/// the measurement's) where that is wider, and, when the track
/// was last updated by another sensor, by that sensor's measurement covariance: a sensor's
/// error is largely a bias (a camera's ground-plane depth at 18 m is off by a metre for many
/// frames), which the filter, assuming independent errors, averages into false confidence. A
/// walker tracked on the camera alone through a radar outage meets its radar detections again.
pub(crate) fn position_chi2(s: &Slot, m: &Measurement, cfg: &TrackConfig) -> f64 {
    let half = 0.5 * s.extent_m.max(m.extent_m);
    let mut r = m.r;
    match outline_cov(s, m, cfg) {
        // The outline, and the measured extent where it is wider (a long vehicle's cluster).
        Some((o, widest)) => r += o + Matrix2::identity() * (half * half - widest).max(0.0),
        None => r += Matrix2::identity() * (half * half),
    }
    if position_sensor(s.last_sources) != position_sensor(m.sources) {
        r += s.last_r;
    }
    s.kf.mahalanobis_sq(centre_of(s, m, cfg), r)
}

/// Where measurement `m` puts the centre of track `s`'s object: a radar measurement sees the
/// faces turned to it, so the centre lies `priors.radar_depth_m` of the class (the measurement's,
/// else the track's) behind it along the line of sight; a camera measurement is already pushed
/// back by the fuser.
pub(crate) fn centre_of(s: &Slot, m: &Measurement, cfg: &TrackConfig) -> Vector2<f64> {
    if m.sources & Track::SRC_RADAR == 0 {
        return m.z();
    }
    let class = if m.class != ObjectClass::Unknown {
        m.class
    } else {
        s.class
    };
    push_back(m.z(), cfg.priors.radar_depth_m.of(class) as f64)
}

/// The radar outline's σ across the heading relative to along it (a car's width over length,
/// 1.8 / 4.5 m).
const OUTLINE_ACROSS_RATIO: f64 = 0.4;

/// Covariance of where on the outline of track `s`'s object a radar measurement lies
/// (`priors.radar_outline_std_m` of its voted class; none while the class is unknown: a fast unknown
/// track may be a cyclist, and the spread measured on cars costs the filter on them): along the
/// heading σ, across it 0.4 σ; isotropic σ when the track moves slower than `motion.vehicle_speed_mps`
/// (heading unknown, or `motion.vehicle_speed_mps` = 0). Used in the update and in the gate.
/// Returns the covariance and its largest variance (σ², the along-heading one); `None` for a
/// camera measurement or a class without a spread.
pub(crate) fn outline_cov(
    s: &Slot,
    m: &Measurement,
    cfg: &TrackConfig,
) -> Option<(Matrix2<f64>, f64)> {
    if m.sources & Track::SRC_RADAR == 0 {
        return None;
    }
    let sigma = cfg.priors.radar_outline_std_m.of(s.class) as f64;
    if sigma <= 0.0 {
        return None;
    }
    let v = s.kf.velocity();
    let speed = v.norm();
    let var = sigma * sigma;
    if !speed.is_finite()
        || cfg.motion.vehicle_speed_mps <= 0.0
        || speed <= cfg.motion.vehicle_speed_mps as f64
    {
        return Some((Matrix2::identity() * var, var));
    }
    let (c, sn) = (v.x / speed, v.y / speed);
    let (along, across) = (var, var * OUTLINE_ACROSS_RATIO * OUTLINE_ACROSS_RATIO);
    let cov = Matrix2::new(
        along * c * c + across * sn * sn,
        (along - across) * c * sn,
        (along - across) * c * sn,
        along * sn * sn + across * c * c,
    );
    Some((cov, along))
}

/// The sensor a measurement's position comes from: the radar's when it has a radar part (a
/// fused measurement is placed at the radar's position), else the camera's.
fn position_sensor(sources: u8) -> u8 {
    if sources & Track::SRC_RADAR != 0 {
        Track::SRC_RADAR
    } else {
        sources
    }
}

/// |Δvr| between a radar measurement's Doppler and the radial velocity the track predicts where
/// it was seen, m/s: `Some(0)` when either has none (or Doppler is off), `None` when the Doppler
/// gate (`gate.doppler_sigma`) forbids the pair. Only a track whose last hit was the radar's is
/// Doppler-gated (a velocity estimated from camera positions alone is not Doppler-grade), and
/// a measurement whose position alone confirms the association (`chi2` ≤
/// `gate.doppler_exempt_chi2`) never is: a manoeuvre (a walker turning round) changes the
/// Doppler at once and the position only gradually.
pub(crate) fn doppler_mismatch(
    s: &Slot,
    m: &Measurement,
    cfg: &TrackConfig,
    chi2: f64,
) -> Option<f64> {
    let Some((dv, sigma)) = doppler_innovation(&s.kf, m, cfg) else {
        return Some(0.0);
    };
    if s.last_sources & Track::SRC_RADAR != 0
        && chi2 > cfg.gate.doppler_exempt_chi2 as f64
        && doppler_outlier(dv, sigma, cfg)
    {
        return None;
    }
    Some(dv.abs())
}

/// Doppler innovation of a radar measurement against `kf`: `(m.vr − u·v, σ)`, σ the track's and
/// the measurement's radial-velocity uncertainty together. `None` when the measurement has no
/// Doppler, Doppler is off (`motion.doppler_std_mps` = 0), or it lies at the radar.
pub(crate) fn doppler_innovation(
    kf: &Kalman,
    m: &Measurement,
    cfg: &TrackConfig,
) -> Option<(f64, f64)> {
    if cfg.motion.doppler_std_mps <= 0.0 || !m.vr_mps.is_finite() {
        return None;
    }
    let (vr, var) = kf.radial_velocity(m.z())?;
    let sigma = (var + (cfg.motion.doppler_std_mps as f64).powi(2)).sqrt();
    Some((m.vr_mps - vr, sigma))
}

/// The innovation lies beyond the Doppler gate (`gate.doppler_sigma` σ; 0 = no gate).
pub(crate) fn doppler_outlier(dv: f64, sigma: f64, cfg: &TrackConfig) -> bool {
    cfg.gate.doppler_sigma > 0.0 && dv.abs() > cfg.gate.doppler_sigma as f64 * sigma
}

/// `z` moved `by_m` further from the sensor origin along its ray (negative: towards it, at
/// most to the origin).
pub(crate) fn push_back(z: Vector2<f64>, by_m: f64) -> Vector2<f64> {
    let r = z.norm();
    if by_m == 0.0 || r < 1e-6 {
        return z;
    }
    z * ((r + by_m).max(0.0) / r)
}
