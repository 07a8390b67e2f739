//! `quadtwin sim`: a scenario simulated and recorded to MCAP, or streamed as Motive would
//! (`--natnet-serve`).

use std::fs::File;
use std::io::BufWriter;
use std::net::Ipv4Addr;
use std::path::PathBuf;

use anyhow::Context as _;
use quadtwin_ingest::UpAxis;
use quadtwin_ingest::natnet;
use quadtwin_twin::{TwinError, record, scenario_file};

use super::{
    Failure, MulticastArgs, create_parent, input, parse_up_axis, parse_version, runtime,
    write_stdout,
};

/// The arguments of `quadtwin sim`.
#[derive(clap::Args)]
pub(crate) struct SimArgs {
    /// Scenario file (TOML), e.g. data/scenarios/paper-circle.toml.
    scenario: PathBuf,
    /// Output MCAP file (required unless --natnet-serve).
    #[arg(long, required_unless_present = "natnet_serve")]
    out: Option<PathBuf>,
    /// Override the flight length, s.
    #[arg(long)]
    duration_s: Option<f64>,
    /// Override the mocap frame rate, Hz (e.g. 120, 240, 360).
    #[arg(long)]
    mocap_rate_hz: Option<f64>,
    /// Override the noise seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Write ground truth every N frames (frames with mocap events or fault changes always).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    truth_every: u32,
    /// Also record per drone the onboard attitude estimate and set-point
    /// (topics /NAME/onboard/attitude and /NAME/onboard/attitude_setpoint).
    #[arg(long)]
    record_onboard: bool,
    /// Also record the formation reference r(t) on /formation/reference
    /// (geometry_msgs/msg/PointStamped), for a twin config with reference.kind = "channel".
    #[arg(long)]
    record_reference: bool,
    /// Instead of writing a file, stream the flight as an OptiTrack Motive NatNet server
    /// (an emulator for trying `quadtwin live` without drones).
    #[arg(long)]
    natnet_serve: bool,
    #[command(flatten)]
    natnet: NatNetServeArgs,
}

/// `quadtwin sim`: the scenario with the command-line overrides, to a file or streamed.
pub(crate) fn run(args: SimArgs) -> Result<(), Failure> {
    let SimArgs {
        scenario,
        out,
        duration_s,
        mocap_rate_hz,
        seed,
        truth_every,
        record_onboard,
        record_reference,
        natnet_serve,
        natnet,
    } = args;
    let mut config = scenario_file::load(&scenario)
        .map_err(TwinError::from)?
        .config;
    if let Some(v) = duration_s {
        config.model.sim.duration_s = v;
    }
    if let Some(v) = mocap_rate_hz {
        config.model.mocap.rate_hz = v;
    }
    if let Some(v) = seed {
        config.model.sim.seed = v;
    }
    let scenario_model = config
        .model
        .validate()
        .with_context(|| format!("{} with command-line overrides", scenario.display()))
        .map_err(input)?;
    match out {
        Some(out) if !natnet_serve => {
            // What was simulated, overrides included, goes into the recording's metadata.
            let scenario_toml = config.to_toml().map_err(runtime)?;
            let options = record::RecordOptions {
                truth_every_frames: truth_every,
                onboard: record_onboard,
                reference: record_reference,
                ..Default::default()
            };
            sim_to_file(scenario_model, &scenario_toml, &out, options)
        }
        _ => serve_natnet(scenario_model, &natnet),
    }
}

/// The emulated Motive server of `sim --natnet-serve`.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct NatNetServeArgs {
    /// NatNet bitstream version to stream: 3.0, 3.1, 4.0 or 4.1.
    #[arg(long, default_value = "4.1", value_parser = parse_version)]
    natnet_version: natnet::Version,
    /// Address the server binds (loopback unless you mean to serve a network).
    #[arg(long, default_value = "127.0.0.1")]
    bind: Ipv4Addr,
    /// Command port (0: any free port, printed at start).
    #[arg(long, default_value_t = 1510)]
    command_port: u16,
    #[command(flatten)]
    multicast: MulticastArgs,
    /// Wall-clock speed-up of the stream (1: real time).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Up axis of the stream: y (Motive's default) or z.
    #[arg(long, default_value = "y", value_parser = parse_up_axis)]
    up_axis: UpAxis,
    /// Wait this long for a client to connect before the flight starts, s (0: start at once).
    #[arg(long, default_value_t = 30.0)]
    wait_for_client_s: f64,
    /// Also send the reference r(t) as live reference datagrams (mocap clock) to this address,
    /// before each frame (for `quadtwin live --reference-udp`).
    #[arg(long, value_name = "IP:PORT")]
    reference_udp_to: Option<std::net::SocketAddr>,
    /// Start streaming this far into the flight, s (the flight is simulated from its start):
    /// a monitor that joins mid-flight.
    #[arg(long, default_value_t = 0.0)]
    skip_s: f64,
    /// Stop streaming at this flight time, s (Motive paused; with --pause-s).
    #[arg(long, requires = "pause_s")]
    pause_at_s: Option<f64>,
    /// ... for this long, s of flight time: the frames captured meanwhile are not sent.
    #[arg(long, requires = "pause_at_s")]
    pause_s: Option<f64>,
    /// Packet faults: probability that a frame datagram is lost.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// ... sent twice.
    #[arg(long, default_value_t = 0.0)]
    duplicate: f64,
    /// ... held back and sent after the next one.
    #[arg(long, default_value_t = 0.0)]
    reorder: f64,
    /// ... cut short.
    #[arg(long, default_value_t = 0.0)]
    truncate: f64,
    /// ... replaced by random bytes.
    #[arg(long, default_value_t = 0.0)]
    garbage: f64,
    /// Seed of the packet faults.
    #[arg(long, default_value_t = 1)]
    fault_seed: u64,
}

fn serve_natnet(
    scenario: quadtwin_model::scenario::Scenario,
    args: &NatNetServeArgs,
) -> Result<(), Failure> {
    use quadtwin_twin::emulator;
    let options = emulator_options(args);
    options.validate()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(runtime)?;
    let version = args.natnet_version;
    let mode = if args.multicast.multicast {
        format!(
            "multicast {}:{}",
            args.multicast.group, args.multicast.data_port
        )
    } else {
        "unicast".to_owned()
    };
    let summary = rt
        .block_on(emulator::serve(scenario, options, |addr| {
            // A failed write here shows at the summary's, after the flight.
            let _ = write_stdout(format_args!(
                "NatNet server (emulated Motive) on {addr}, NatNet {}.{}, {mode}; waiting for a client\n",
                version.major, version.minor
            ));
        }))?;
    let s = &summary.server;
    let json = serde_json::json!({
        "frames": summary.frames,
        "paused_frames": summary.paused_frames,
        "duration_s": summary.duration_s,
        "datagrams_sent": s.frame_datagrams_sent,
        "dropped": s.dropped,
        "duplicated": s.duplicated,
        "reordered": s.reordered,
        "truncated": s.truncated,
        "garbage": s.garbage,
        "connects": s.connects,
        "modeldefs_sent": s.modeldefs_sent,
    });
    sayln!(
        "streamed {:.1} s of flight, {} frames",
        summary.duration_s,
        summary.frames
    );
    sayln!("emulator summary: {json}");
    Ok(())
}

/// The emulator's options from the arguments (checked by [`quadtwin_twin::emulator`]).
fn emulator_options(args: &NatNetServeArgs) -> quadtwin_twin::emulator::EmulatorOptions {
    use quadtwin_twin::emulator;
    let faults = natnet::PacketFaults {
        loss: args.loss,
        duplicate: args.duplicate,
        reorder: args.reorder,
        truncate: args.truncate,
        garbage: args.garbage,
        seed: args.fault_seed,
    };
    let server = natnet::ServerConfig {
        bind_ip: args.bind,
        command_port: args.command_port,
        version: args.natnet_version,
        transport: if args.multicast.multicast {
            natnet::ServerTransport::Multicast {
                group: args.multicast.group,
                data_port: args.multicast.data_port,
                interface: args.bind,
            }
        } else {
            natnet::ServerTransport::Unicast
        },
        faults,
        ..natnet::ServerConfig::default()
    };
    emulator::EmulatorOptions {
        server,
        speed: args.speed,
        up_axis: args.up_axis,
        wait_for_client_s: (args.wait_for_client_s > 0.0).then_some(args.wait_for_client_s),
        reference_to: args.reference_udp_to,
        skip_s: args.skip_s,
        pause: args
            .pause_at_s
            .zip(args.pause_s)
            .map(|(at_s, for_s)| emulator::Pause { at_s, for_s }),
    }
}

fn sim_to_file(
    scenario: quadtwin_model::scenario::Scenario,
    scenario_toml: &str,
    out: &std::path::Path,
    options: record::RecordOptions,
) -> Result<(), Failure> {
    create_parent(out).map_err(runtime)?;
    let file = File::create(out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(runtime)?;
    let started = std::time::Instant::now();
    let (summary, writer) =
        record::record_simulation(scenario, scenario_toml, BufWriter::new(file), options)
            .map_err(TwinError::from)?;
    writer
        .into_inner()
        .map_err(|e| runtime(e.into_error()))?
        .sync_all()
        .map_err(runtime)?;
    print_sim_summary(&summary, out, started.elapsed().as_secs_f64())?;
    Ok(())
}

fn print_sim_summary(
    summary: &record::RecordSummary,
    out: &std::path::Path,
    wall_s: f64,
) -> Result<(), Failure> {
    sayln!(
        "simulated {:.1} s, {} mocap frames, in {:.2} s ({:.0}x real time)",
        summary.duration_s,
        summary.frames,
        wall_s,
        summary.duration_s / wall_s.max(1e-9)
    );
    sayln!(
        "{:<8} {:>7} {:>7} {:>7} {:>13} {:>12} {:>12}",
        "drone",
        "poses",
        "missing",
        "glitch",
        "max |pitch|",
        "max |roll|",
        "|e| rms/max"
    );
    for d in &summary.drones {
        sayln!(
            "{:<8} {:>7} {:>7} {:>7} {:>12.1}° {:>11.1}° {:>5.3}/{:.3} m",
            d.name,
            d.poses,
            d.missing,
            d.glitches,
            d.max_abs_pitch_rad.to_degrees(),
            d.max_abs_roll_rad.to_degrees(),
            d.formation_error_rms_m,
            d.formation_error_max_m
        );
    }
    sayln!("wrote {}", out.display());
    Ok(())
}
