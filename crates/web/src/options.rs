//! The dashboard's settings as a user gives them (the `--web` flags of `ncasense live`,
//! `replay` and `swarm run`, a clap group under the `clap` feature), and the server settings
//! they make: loopback by default, another address only with `--web-allow-remote`, which makes
//! a random access token that the page's commands need.

use std::net::SocketAddr;
use std::path::PathBuf;

use crate::message::Hello;
use crate::server::ServerConfig;

/// The dashboard's options.
#[derive(Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct WebOptions {
    /// Serve the live dashboard in the browser at this address (default 127.0.0.1:8080; port 0
    /// picks a free one). Its address is printed on stderr.
    #[cfg_attr(
        feature = "clap",
        arg(long, num_args = 0..=1, default_missing_value = crate::DEFAULT_ADDR, value_name = "ADDR")
    )]
    pub web: Option<SocketAddr>,
    /// Allow --web on an address other than loopback: a random access token is printed, and
    /// the page's commands need it.
    #[cfg_attr(feature = "clap", arg(long))]
    pub web_allow_remote: bool,
    /// With --web-allow-remote: pages without the token may watch (read-only).
    #[cfg_attr(feature = "clap", arg(long))]
    pub web_public_view: bool,
    /// Folder of the recordings started from the page (one subfolder each). `live` and
    /// `replay` only: the swarm's page has no recording button, so `swarm` ignores it.
    #[cfg_attr(feature = "clap", arg(long, default_value = "recordings"))]
    pub web_record_dir: PathBuf,
}

impl Default for WebOptions {
    /// No dashboard; recordings under `recordings`.
    fn default() -> Self {
        WebOptions { web: None, web_allow_remote: false, web_public_view: false, web_record_dir: "recordings".into() }
    }
}

/// A `--web` address that is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--web {0}: not a loopback address; binding it needs --web-allow-remote (commands then need a token)")]
pub struct RemoteRefused(pub SocketAddr);

impl WebOptions {
    /// The server's settings for `addr` telling pages `hello` (Ctrl-C caught): no token on a
    /// loopback address, a random 128-bit one elsewhere with `--web-allow-remote`, refused
    /// without it.
    pub fn server_config(&self, addr: SocketAddr, hello: Hello) -> Result<ServerConfig, RemoteRefused> {
        let token = if addr.ip().is_loopback() {
            None
        } else if self.web_allow_remote {
            Some(format!("{:032x}", rand::random::<u128>()))
        } else {
            return Err(RemoteRefused(addr));
        };
        Ok(ServerConfig { addr, hello, token, public_view: self.web_public_view, catch_ctrl_c: true })
    }
}

/// The line that tells the user where the page is (with its token, if any).
pub fn address_line(server: &crate::DashboardServer, config: &ServerConfig) -> String {
    let query = config.token.as_ref().map(|t| format!("?token={t}")).unwrap_or_default();
    format!("dashboard at http://{}/{query} (Ctrl-C stops)", server.local_addr())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::BoardDrawing;

    fn hello() -> Hello {
        Hello {
            board: BoardDrawing::paper(4, 4),
            source: "test".into(),
            model: "m".into(),
            unit: "g".into(),
            replay: false,
            control: true,
        }
    }

    #[test]
    fn remote_addresses_need_the_flag_and_get_a_token() {
        let local: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let remote: SocketAddr = "0.0.0.0:0".parse().unwrap();
        let o = WebOptions::default();
        assert_eq!(o.server_config(local, hello()).unwrap().token, None);
        let e = o.server_config(remote, hello()).unwrap_err();
        assert!(e.to_string().contains("--web-allow-remote"), "{e}");
        let allowed = WebOptions { web_allow_remote: true, web_public_view: true, ..o };
        let c = allowed.server_config(remote, hello()).unwrap();
        assert_eq!(c.token.as_ref().map(String::len), Some(32));
        assert!(c.public_view && c.catch_ctrl_c);
        assert_ne!(c.token, allowed.server_config(remote, hello()).unwrap().token, "a fresh token each time");
    }
}
