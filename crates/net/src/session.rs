//! Opening a Zenoh session from a [`ZenohSection`] (feature `zenoh`).
//!
//! Multicast and gossip scouting are off: every node reaches exactly the endpoints its config
//! names (a site's router), nothing is discovered on the LAN by accident.

use std::path::Path;

use zenoh::Wait;

use crate::config::{Mode, ZenohSection};

/// Errors of [`open`].
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A file the config names could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Zenoh refused a config value.
    #[error("zenoh config {key}: {reason}")]
    Config {
        /// The Zenoh config key.
        key: String,
        /// Zenoh's message.
        reason: String,
    },
    /// The session could not be opened (no router reachable, authentication refused, ...).
    #[error("opening the zenoh session ({mode}, connect {connect:?}, listen {listen:?}): {reason}")]
    Open {
        /// Mode.
        mode: &'static str,
        /// Connect endpoints.
        connect: Vec<String>,
        /// Listen endpoints.
        listen: Vec<String>,
        /// Zenoh's message.
        reason: String,
    },
}

fn read(path: &Path) -> Result<String, SessionError> {
    std::fs::read_to_string(path).map_err(|source| SessionError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn json_str(s: &str) -> String {
    serde_json_escape(s)
}

/// A JSON string literal (Zenoh config values are JSON5).
fn serde_json_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| json_str(s)).collect();
    format!("[{}]", items.join(","))
}

/// The Zenoh config a section describes.
pub fn zenoh_config(z: &ZenohSection) -> Result<zenoh::Config, SessionError> {
    let mut c = match &z.config_file {
        Some(p) => {
            let text = read(p)?;
            zenoh::Config::from_json5(&text).map_err(|e| SessionError::Config {
                key: p.display().to_string(),
                reason: e.to_string(),
            })?
        }
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| SessionError::Config {
                key: key.to_owned(),
                reason: e.to_string(),
            })
    };
    set("mode", json_str(z.mode.name()))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set("connect/endpoints", json_list(&z.connect))?;
    set("listen/endpoints", json_list(&z.listen))?;
    if z.mode != Mode::Router {
        set("connect/timeout_ms", z.connect_timeout_ms().to_string())?;
        set("connect/exit_on_failure", "true".into())?;
    }
    set(
        "connect/retry",
        format!(
            "{{\"period_init_ms\": 100, \"period_max_ms\": {}, \"period_increase_factor\": 2}}",
            z.reconnect_max_ms()
        ),
    )?;
    if let Some(p) = &z.tls_root_ca {
        set(
            "transport/link/tls/root_ca_certificate",
            json_str(&p.display().to_string()),
        )?;
    }
    if let Some(p) = &z.tls_listen_certificate {
        set(
            "transport/link/tls/listen_certificate",
            json_str(&p.display().to_string()),
        )?;
    }
    if let Some(p) = &z.tls_listen_private_key {
        set(
            "transport/link/tls/listen_private_key",
            json_str(&p.display().to_string()),
        )?;
    }
    if let Some(u) = &z.user {
        set("transport/auth/usrpwd/user", json_str(u))?;
    }
    if let Some(p) = &z.password_file {
        let pw = read(p)?;
        set(
            "transport/auth/usrpwd/password",
            json_str(pw.trim_end_matches(['\n', '\r'])),
        )?;
    }
    if let Some(p) = &z.users_file {
        set(
            "transport/auth/usrpwd/dictionary_file",
            json_str(&p.display().to_string()),
        )?;
    }
    if let Some(p) = &z.acl_file {
        set("access_control", read(p)?)?;
    }
    Ok(c)
}

/// Opens the session a section describes.
pub fn open(z: &ZenohSection) -> Result<zenoh::Session, SessionError> {
    let c = zenoh_config(z)?;
    zenoh::open(c).wait().map_err(|e| SessionError::Open {
        mode: z.mode.name(),
        connect: z.connect.clone(),
        listen: z.listen.clone(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_of_a_client() {
        let z = ZenohSection::client("tcp/127.0.0.1:7447");
        let c = zenoh_config(&z).unwrap();
        let s = format!("{c}");
        assert!(s.contains("127.0.0.1:7447"), "{s}");
        assert_eq!(serde_json_escape("a\"b"), "\"a\\\"b\"");
    }

    #[test]
    fn a_missing_file_is_named() {
        let z = ZenohSection {
            acl_file: Some("/nonexistent/acl.json5".into()),
            ..ZenohSection::client("tcp/127.0.0.1:7447")
        };
        let e = zenoh_config(&z).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/acl.json5"), "{e}");
    }
}
