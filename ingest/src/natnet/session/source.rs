//! Which datagrams come from the server: its IP, and the port each kind of message comes from.
//!
//! Replies to commands (NAT_SERVERINFO, NAT_MODELDEF, NAT_RESPONSE) come from the server's
//! command port, the one NAT_CONNECT went to: from any other port they are dropped and
//! counted. The source port of frame datagrams is not documented (protocol notes, open
//! question 3), so it is learnt: the port of the first datagram after a (re)connect that
//! decodes as a frame is the frame port until the next reconnect (whatever it sends is the
//! server's), and datagrams from any other port are dropped and counted. A frame from the
//! command port makes the command port the frame port, whatever was learnt before: random
//! bytes or a forged frame from another port of the server's IP cannot keep the frame port.

use std::net::{Ipv4Addr, SocketAddr};

/// Message id of NAT_FRAMEOFDATA.
const FRAME_OF_DATA: u16 = 7;

/// What [`SourceFilter::admit`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Source {
    /// From the server.
    Server,
    /// From another IP.
    ForeignIp,
    /// From the server's IP but a port that is not the one this kind of message comes from.
    ForeignPort,
    /// A frame from another port of the server's IP while no frame port is known: the
    /// server's only if it decodes as a frame (then [`SourceFilter::pin_frame_port`]).
    FrameCandidate,
}

/// The server's address and the frame port learnt.
#[derive(Debug, Clone)]
pub(super) struct SourceFilter {
    server_ip: Ipv4Addr,
    command_port: u16,
    frame_port: Option<u16>,
}

impl SourceFilter {
    pub(super) fn new(server_ip: Ipv4Addr, command_port: u16) -> Self {
        Self {
            server_ip,
            command_port,
            frame_port: None,
        }
    }

    /// Where the datagram `bytes` from `from` comes from (a first frame pins the frame port).
    pub(super) fn admit(&mut self, from: SocketAddr, bytes: &[u8]) -> Source {
        if from.ip() != self.server_ip {
            return Source::ForeignIp;
        }
        let is_frame =
            bytes.len() >= 2 && u16::from_le_bytes([bytes[0], bytes[1]]) == FRAME_OF_DATA;
        let port = from.port();
        if port == self.command_port {
            // Unicast servers send frames from the command port too.
            if is_frame {
                self.frame_port = Some(port);
            }
            return Source::Server;
        }
        match self.frame_port {
            // What else the frame port sends (a damaged frame) is the server's to decode.
            Some(p) if p == port => Source::Server,
            None if is_frame => Source::FrameCandidate,
            _ => Source::ForeignPort,
        }
    }

    /// A [`Source::FrameCandidate`] from `port` decoded as a frame: `port` is the frame port.
    pub(super) fn pin_frame_port(&mut self, port: u16) {
        self.frame_port = Some(port);
    }

    /// A reconnect: the frame port is learnt again.
    pub(super) fn reset(&mut self) {
        self.frame_port = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_only_from_the_command_port_frames_only_from_the_first_frames_port() {
        let ip = Ipv4Addr::LOCALHOST;
        let mut filter = SourceFilter::new(ip, 1510);
        let info = [1u8, 0, 0, 0];
        let frame = [7u8, 0, 0, 0];
        let at = |port| SocketAddr::from((ip, port));
        assert_eq!(filter.admit(at(1510), &info), Source::Server);
        assert_eq!(filter.admit(at(40_000), &info), Source::ForeignPort);
        assert_eq!(filter.admit(at(1511), &frame), Source::FrameCandidate);
        filter.pin_frame_port(1511);
        assert_eq!(filter.admit(at(40_000), &frame), Source::ForeignPort);
        assert_eq!(filter.admit(at(1511), &frame), Source::Server);
        let other_ip = SocketAddr::from((Ipv4Addr::new(127, 0, 0, 2), 1510));
        assert_eq!(filter.admit(other_ip, &info), Source::ForeignIp);
        filter.reset();
        assert_eq!(filter.admit(at(40_000), &frame), Source::FrameCandidate);
        filter.pin_frame_port(40_000);
        // Frames from the command port take the frame port back.
        assert_eq!(filter.admit(at(1510), &frame), Source::Server);
        assert_eq!(filter.admit(at(40_000), &frame), Source::ForeignPort);
    }
}
