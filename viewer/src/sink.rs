//! Where a recording goes: an `.rrd` file (the default), a running viewer
//! over gRPC, or a viewer spawned for it.
//!
//! WARNING: rerun's `connect_grpc` never fails when nothing listens: it
//! buffers, retries in the background and drops the data once the stream
//! is dropped. [`open`] therefore probes the address with a plain TCP
//! connect first, and [`finish`] flushes with a deadline, so that the user
//! hears "no viewer at URL" instead of losing the recording silently.

use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;

use rerun::RecordingStreamBuilder;

use crate::identity::App;
use crate::scene::Scene;
use rerun::blueprint::Blueprint;

use crate::error::{Result, ViewerError};

/// The address a viewer started with `rerun` listens on.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// How long the probe waits for the viewer's TCP port.
const PROBE_TIMEOUT: Duration = Duration::from_secs(2);

/// How long [`finish`] waits for a viewer to take the recording.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(30);

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Write an `.rrd` file (open it with `rerun FILE.rrd`).
    Save(PathBuf),
    /// Stream to a running viewer at this URL (see [`normalise_url`]).
    Connect(String),
    /// Start a viewer (`rerun` on `PATH`) and stream to it.
    Spawn,
}

/// `HOST:PORT` or a `rerun+http://HOST:PORT/proxy` URL as the proxy URL
/// rerun expects, with the socket address to probe.
pub fn normalise_url(url: &str) -> Result<(String, String)> {
    let bad = || ViewerError::BadUrl { url: url.into() };
    let rest = ["rerun+http://", "rerun+https://", "rerun://", "http://"]
        .iter()
        .find_map(|p| url.strip_prefix(p));
    let (host_port, full) = match rest {
        Some(r) => {
            let hp = r.split('/').next().unwrap_or("");
            let full = if r.trim_end_matches('/').ends_with("/proxy") {
                url.to_string()
            } else {
                format!("rerun+http://{hp}/proxy")
            };
            (hp.to_string(), full)
        }
        None if !url.contains('/') => (url.to_string(), format!("rerun+http://{url}/proxy")),
        None => return Err(bad()),
    };
    let Some((host, port)) = host_port.rsplit_once(':') else {
        return Err(bad());
    };
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad());
    }
    Ok((full, host_port))
}

/// Whether a viewer accepts TCP connections at `url`: resolves it and
/// connects with a 2 s timeout per address.
pub fn probe(url: &str) -> Result<SocketAddr> {
    let (full, host_port) = normalise_url(url)?;
    let addrs: Vec<SocketAddr> = host_port
        .to_socket_addrs()
        .map_err(|e| ViewerError::NoViewer {
            url: full.clone(),
            detail: format!("cannot resolve {host_port}: {e}"),
        })?
        .collect();
    let mut last = String::from("no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, PROBE_TIMEOUT) {
            Ok(_) => return Ok(a),
            Err(e) => last = format!("{a}: {e}"),
        }
    }
    Err(ViewerError::NoViewer {
        url: full,
        detail: last,
    })
}

/// A recording stream on `sink`, of kind `app`, laid out by `blueprint`
/// (sent first, and made active). `Connect` probes the viewer first and
/// fails with [`ViewerError::NoViewer`] when nothing listens.
pub fn open(app: App, sink: &Sink, blueprint: Option<Blueprint>) -> Result<rerun::RecordingStream> {
    open_as(app, None, sink, blueprint)
}

/// The recording of `scene` on `sink` ([`open`]): of the scene's kind,
/// under its recording id, laid out by its blueprint, with the properties
/// that say what it holds ([`Scene::send_properties`]).
pub fn open_scene(sink: &Sink, scene: &Scene) -> Result<rerun::RecordingStream> {
    let rec = open_as(
        scene.app(),
        Some(scene.recording_id()),
        sink,
        Some(scene.blueprint()),
    )?;
    scene.send_properties(&rec)?;
    Ok(rec)
}

fn open_as(
    app: App,
    recording_id: Option<String>,
    sink: &Sink,
    blueprint: Option<Blueprint>,
) -> Result<rerun::RecordingStream> {
    let mut b = RecordingStreamBuilder::new(app.id());
    if let Some(id) = recording_id {
        b = b.recording_id(id);
    }
    if let Some(bp) = blueprint {
        b = b.with_blueprint(bp);
    }
    Ok(match sink {
        Sink::Save(path) => b.save(path)?,
        Sink::Connect(url) => {
            let (full, _) = normalise_url(url)?;
            probe(&full)?;
            b.connect_grpc_opts(full)?
        }
        Sink::Spawn => b.spawn()?,
    })
}

/// Flushes `rec` to its sink: a file is complete when this returns; a
/// viewer has taken everything, or the error says it did not.
pub fn finish(rec: &rerun::RecordingStream, sink: &Sink) -> Result<()> {
    match rec.flush_with_timeout(FLUSH_TIMEOUT) {
        Ok(()) => Ok(()),
        Err(e) => Err(match sink {
            Sink::Save(p) => ViewerError::Io {
                path: p.display().to_string(),
                detail: format!("writing the recording: {e}"),
            },
            Sink::Connect(url) => ViewerError::Flush {
                url: url.clone(),
                seconds: FLUSH_TIMEOUT.as_secs(),
                detail: e.to_string(),
            },
            Sink::Spawn => ViewerError::Flush {
                url: "the spawned viewer".into(),
                seconds: FLUSH_TIMEOUT.as_secs(),
                detail: e.to_string(),
            },
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_urls_normalise_to_the_proxy_form() {
        assert_eq!(
            normalise_url("127.0.0.1:9876").unwrap().0,
            "rerun+http://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            normalise_url("rerun+http://localhost:9000/proxy").unwrap(),
            (
                "rerun+http://localhost:9000/proxy".to_string(),
                "localhost:9000".to_string()
            )
        );
        assert_eq!(
            normalise_url("rerun+http://localhost:9000").unwrap().0,
            "rerun+http://localhost:9000/proxy"
        );
        for bad in ["localhost", "rerun+http://:9876/proxy", "a/b", "h:notaport"] {
            assert!(
                matches!(normalise_url(bad), Err(ViewerError::BadUrl { .. })),
                "{bad}"
            );
        }
    }

    #[test]
    fn inv_probe_of_a_closed_port_fails_fast_and_names_the_url() {
        // A port just released by the OS: nothing listens there.
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let url = format!("127.0.0.1:{port}");
        let t0 = std::time::Instant::now();
        let e = probe(&url).unwrap_err();
        // Refused at once on loopback; the 2 s timeout bounds it otherwise.
        assert!(t0.elapsed() < Duration::from_secs(3));
        let msg = e.to_string();
        assert!(msg.contains(&format!("127.0.0.1:{port}")), "{msg}");
        assert!(msg.contains("no rerun viewer is listening"), "{msg}");
    }
}
