//! The `[zenoh]` section shared by `rcmot-bridge` and `rcmot-fleet` configs, and the rig poses.
//!
//! ```
//! let z: rcmot_net::ZenohSection = toml::from_str(
//!     "mode = \"client\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n",
//! ).unwrap();
//! rcmot_config::Validate::validate(&z).unwrap();
//! ```

use std::path::PathBuf;

use rcmot_config::{Invalid, Validate};
use serde::{Deserialize, Serialize};

/// Zenoh node mode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Connects to one router (rigs, the fleet): the default.
    #[default]
    Client,
    /// Peer-to-peer (connects to and accepts peers).
    Peer,
    /// Router (the server): routes between clients, enforces authentication and access control.
    Router,
}

impl Mode {
    /// The Zenoh name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Client => "client",
            Self::Peer => "peer",
            Self::Router => "router",
        }
    }
}

/// How to reach the Zenoh network (docs/fleet.md, "Configuration").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSection {
    /// `client` (default), `peer` or `router`.
    pub mode: Mode,
    /// Endpoints to connect to: `tcp/<host>:<port>` or `tls/<host>:<port>`.
    pub connect: Vec<String>,
    /// Endpoints to listen on (routers; peers): `tcp/<addr>:<port>` or `tls/<addr>:<port>`.
    pub listen: Vec<String>,
    /// How long opening the session waits for the `connect` endpoints (ms; 0 = fail at once
    /// when none answers).
    pub connect_timeout_ms: u64,
    /// Longest pause between two reconnection attempts after a link was lost (ms).
    pub reconnect_max_ms: u64,
    /// TLS: the certificate authority (PEM) that signed the router's certificate (connecting
    /// side) or the clients' certificates (listening side with `tls_mtls`).
    pub tls_root_ca: Option<PathBuf>,
    /// TLS, listening side: the certificate (PEM).
    pub tls_listen_certificate: Option<PathBuf>,
    /// TLS, listening side: the private key (PEM).
    pub tls_listen_private_key: Option<PathBuf>,
    /// User name for user/password authentication.
    pub user: Option<String>,
    /// File holding the password (one line; keep it private: mode 0600).
    pub password_file: Option<PathBuf>,
    /// Router: the user/password dictionary (`user:password` per line) that clients must match.
    pub users_file: Option<PathBuf>,
    /// Router: a JSON5 file with Zenoh's `access_control` object (rules, subjects, policies).
    pub acl_file: Option<PathBuf>,
    /// A full Zenoh JSON5 config applied first (anything the fields above do not cover).
    pub config_file: Option<PathBuf>,
}

impl ZenohSection {
    /// A client of the router at `endpoint`.
    pub fn client(endpoint: &str) -> Self {
        Self {
            connect: vec![endpoint.to_owned()],
            ..Self::default()
        }
    }

    /// The effective connect timeout (default 10 s).
    pub fn connect_timeout_ms(&self) -> u64 {
        if self.connect_timeout_ms == 0 && self.mode != Mode::Router {
            10_000
        } else {
            self.connect_timeout_ms
        }
    }

    /// The effective reconnect pause (default 1 s).
    pub fn reconnect_max_ms(&self) -> u64 {
        if self.reconnect_max_ms == 0 {
            1_000
        } else {
            self.reconnect_max_ms
        }
    }
}

fn check_endpoints(field: &str, list: &[String]) -> Result<bool, Invalid> {
    let mut tls = false;
    for (i, e) in list.iter().enumerate() {
        let (proto, addr) = e.split_once('/').unwrap_or(("", ""));
        match proto {
            "tcp" => {}
            "tls" => tls = true,
            _ => {
                return Err(Invalid::new(
                    format!("{field}[{i}]"),
                    format!(
                        "{e:?}: expected tcp/<host>:<port> or tls/<host>:<port> (the only transports built in)"
                    ),
                ));
            }
        }
        if !addr.contains(':') {
            return Err(Invalid::new(
                format!("{field}[{i}]"),
                format!("{e:?}: no port"),
            ));
        }
    }
    Ok(tls)
}

impl Validate for ZenohSection {
    fn validate(&self) -> Result<(), Invalid> {
        let tls_connect = check_endpoints("connect", &self.connect)?;
        let tls_listen = check_endpoints("listen", &self.listen)?;
        if self.mode == Mode::Client && self.connect.is_empty() {
            return Err(Invalid::new(
                "connect",
                "a client needs at least one endpoint (the router)",
            ));
        }
        if self.mode == Mode::Router && self.listen.is_empty() {
            return Err(Invalid::new(
                "listen",
                "a router needs an endpoint to listen on",
            ));
        }
        if tls_connect && self.tls_root_ca.is_none() {
            return Err(Invalid::new(
                "tls_root_ca",
                "a tls/ endpoint in connect needs the CA that signed the router's certificate",
            ));
        }
        if tls_listen
            && (self.tls_listen_certificate.is_none() || self.tls_listen_private_key.is_none())
        {
            return Err(Invalid::new(
                "tls_listen_certificate",
                "a tls/ endpoint in listen needs tls_listen_certificate and tls_listen_private_key",
            ));
        }
        if self.password_file.is_some() && self.user.is_none() {
            return Err(Invalid::new("user", "password_file is set but user is not"));
        }
        if let Some(u) = &self.user
            && (u.is_empty() || u.contains(':') || u.contains('\n'))
        {
            return Err(Invalid::new("user", "empty, or contains ':' or a newline"));
        }
        Ok(())
    }
}

/// A rig's pose in the site frame: where its radar stands and where it looks.
///
/// Same convention as the simulator's radar pose: the rig frame has x to the right and y along
/// the boresight; `yaw_deg` turns the boresight from site +y towards site +x.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigPose {
    /// Radar position, site x (m).
    pub x_m: f64,
    /// Radar position, site y (m).
    pub y_m: f64,
    /// Boresight yaw from site +y towards +x (degrees).
    pub yaw_deg: f64,
}

impl RigPose {
    /// Rig-frame point → site frame.
    pub fn site_from_rig(&self, x: f64, y: f64) -> [f64; 2] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        [self.x_m + c * x + s * y, self.y_m - s * x + c * y]
    }

    /// Rig-frame vector → site frame.
    pub fn site_vec_from_rig(&self, x: f64, y: f64) -> [f64; 2] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        [c * x + s * y, -s * x + c * y]
    }

    /// Site-frame point → rig frame.
    pub fn rig_from_site(&self, x: f64, y: f64) -> [f64; 2] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        let (dx, dy) = (x - self.x_m, y - self.y_m);
        [c * dx - s * dy, s * dx + c * dy]
    }
}

impl Validate for RigPose {
    fn validate(&self) -> Result<(), Invalid> {
        for (f, v) in [
            ("x_m", self.x_m),
            ("y_m", self.y_m),
            ("yaw_deg", self.yaw_deg),
        ] {
            if !v.is_finite() || v.abs() > 1e6 {
                return Err(Invalid::new(
                    f,
                    format!("must be finite and within ±1e6, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let p = RigPose {
            x_m: -20.0,
            y_m: -20.0,
            yaw_deg: 45.0,
        };
        // 10 m along the boresight lands on the diagonal towards the centre.
        let s = p.site_from_rig(0.0, 10.0);
        assert!((s[0] - (-20.0 + 10.0 / 2f64.sqrt())).abs() < 1e-9);
        assert!((s[1] - (-20.0 + 10.0 / 2f64.sqrt())).abs() < 1e-9);
        let r = p.rig_from_site(s[0], s[1]);
        assert!((r[0]).abs() < 1e-9 && (r[1] - 10.0).abs() < 1e-9);
        // To the right of a boresight looking +x is -y.
        let q = RigPose {
            yaw_deg: 90.0,
            ..Default::default()
        };
        let v = q.site_vec_from_rig(1.0, 0.0);
        assert!((v[0]).abs() < 1e-9 && (v[1] + 1.0).abs() < 1e-9);
    }

    #[test]
    fn zenoh_section_checks() {
        let bad = |t: &str| {
            let z: ZenohSection = toml::from_str(t).unwrap();
            z.validate().unwrap_err().field
        };
        assert_eq!(bad("connect = [\"udp/1.2.3.4:5\"]"), "connect[0]");
        assert_eq!(bad("connect = [\"tls/1.2.3.4:5\"]"), "tls_root_ca");
        assert_eq!(bad("mode = \"router\""), "listen");
        assert_eq!(
            bad("mode = \"router\"\nlisten = [\"tls/0.0.0.0:1\"]"),
            "tls_listen_certificate"
        );
        assert_eq!(
            bad("connect = [\"tcp/h:1\"]\npassword_file = \"p\""),
            "user"
        );
        assert!(toml::from_str::<ZenohSection>("bogus = 1").is_err());
    }
}
