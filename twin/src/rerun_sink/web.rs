//! `--serve-web`: Rerun's web viewer (the SDK's `web_viewer` feature: the viewer's HTML, JS and
//! Wasm built into the binary from the `re_web_viewer_server` crate) served over HTTP, and a gRPC
//! server the page connects to for the session's data — both bound to the address given only.

use std::net::{IpAddr, SocketAddr, TcpListener};

use rerun::sink::LogSink;

use crate::error::Context as _;

/// Rerun's web viewer port by default (`rerun --web-viewer`'s).
pub const DEFAULT_WEB_PORT: u16 = 9090;

/// Where the web viewer and its data are served.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WebServe {
    /// The address both servers bind (`127.0.0.1` unless the lab network should see them).
    pub bind: IpAddr,
    /// The web viewer's HTTP port.
    pub web_port: u16,
    /// The gRPC port the page reads the session from.
    pub grpc_port: u16,
}

impl WebServe {
    /// Both ports on `bind`: `web_port` and, for the data, the one after it.
    pub fn new(bind: IpAddr, web_port: u16) -> Result<Self, crate::TwinError> {
        let grpc_port = web_port.checked_add(1).ok_or_else(|| {
            crate::TwinError::option(
                "--web-port",
                web_port,
                "the data port after it is past 65535",
            )
        })?;
        Ok(Self {
            bind,
            web_port,
            grpc_port,
        })
    }

    /// The gRPC address the viewer page connects to.
    pub fn grpc_url(&self) -> String {
        format!(
            "rerun+http://{}/proxy",
            SocketAddr::new(self.bind, self.grpc_port)
        )
    }

    /// The page to open in a browser: the web viewer, told where the data is.
    pub fn viewer_url(&self) -> String {
        let page = SocketAddr::new(self.bind, self.web_port);
        let data: String = self
            .grpc_url()
            .bytes()
            .map(|b| match b {
                b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                    char::from(b).to_string()
                }
                _ => format!("%{b:02X}"),
            })
            .collect();
        format!("http://{page}/?url={data}")
    }
}

/// The running servers: the gRPC one is a sink of the recording stream; the web one lives as
/// long as this.
pub(super) struct Served {
    /// `re_web_viewer_server::WebViewerServer`, a type the SDK does not re-export.
    _web: Box<dyn std::any::Any + Send>,
}

/// Starts both servers; the gRPC one as a log sink for the recording stream.
pub(super) fn start(serve: &WebServe) -> crate::error::Result<(Box<dyn LogSink>, Served)> {
    // The SDK's gRPC server binds on its own thread and only logs a failure; check first that
    // the port is free, so that a port in use is an error here (a race remains, of milliseconds).
    let grpc_addr = SocketAddr::new(serve.bind, serve.grpc_port);
    drop(
        TcpListener::bind(grpc_addr)
            .with_context(|| format!("--serve-web: binding the viewer's data port {grpc_addr}"))?,
    );
    let options = rerun::ServerOptions {
        // The page is served from our own origin; a browser on the lab network sends it.
        cors_allowed_origins: vec![format!(
            "http://{}",
            SocketAddr::new(serve.bind, serve.web_port)
        )],
        ..Default::default()
    };
    let grpc =
        rerun::grpc_server::GrpcServerSink::new(&serve.bind.to_string(), serve.grpc_port, options)
            .map_err(crate::TwinError::rerun)
            .with_context(|| format!("--serve-web: the data server on {grpc_addr}"))?;
    let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
        bind_ip: serve.bind.to_string(),
        web_port: serve.web_port.into(),
        connect_to: vec![serve.grpc_url()],
        open_browser: false,
        ..Default::default()
    })
    .map_err(crate::TwinError::rerun)
    .with_context(|| {
        format!(
            "--serve-web: serving the web viewer on {}",
            SocketAddr::new(serve.bind, serve.web_port)
        )
    })?;
    Ok((
        Box::new(grpc),
        Served {
            _web: Box::new(web),
        },
    ))
}

/// Blocks until Ctrl-C (or SIGTERM): how long `replay --serve-web` keeps serving the flight.
pub fn wait_for_ctrl_c() -> crate::error::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        #[cfg(unix)]
        {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
            tokio::select! {
                r = tokio::signal::ctrl_c() => r,
                _ = term.recv() => Ok(()),
            }
        }
        #[cfg(not(unix))]
        tokio::signal::ctrl_c().await
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_url_names_the_page_and_its_data_on_the_bound_address() {
        let serve = WebServe::new(
            "127.0.0.1".parse().unwrap_or(IpAddr::from([127, 0, 0, 1])),
            9090,
        );
        let Ok(serve) = serve else {
            panic!("9090 is a valid port");
        };
        assert_eq!(serve.grpc_port, 9091);
        assert_eq!(
            serve.viewer_url(),
            "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9091%2Fproxy"
        );
        assert!(WebServe::new(IpAddr::from([127, 0, 0, 1]), 65535).is_err());
    }
}
