//! Reads the W1 workload (4 drones × 240 Hz × 10 min, a zstd-chunked MCAP) with [`PoseReader`]
//! several times and prints wall and CPU time per read, their medians, poses/s, the real-time
//! factor, and digests of the item stream and of the report (to check that a change of the
//! reader keeps its output bit for bit).
//!
//! `cargo bench -p quadtwin-ingest --bench read_w1`; the file is `$QUADTWIN_W1_MCAP` (default
//! `/tmp/W1.mcap`), the number of reads `$QUADTWIN_READ_REPS` (default 5).

use std::time::{Duration, Instant};

use quadtwin_ingest::{IngestReport, PoseReader, ReadItem, ReaderOptions};

/// The simulated flight's length: the real-time factor is this over the wall time of a read.
const FLIGHT_S: f64 = 600.0;

/// An FNV-1a-like hash over 64-bit words (byte-wise FNV was ~10 % of a read): enough to tell
/// two item streams apart.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn u64(&mut self, n: u64) {
        self.0 = (self.0 ^ n).wrapping_mul(0x0100_0000_01b3).rotate_left(29);
    }
    /// Length first, so that ("ab", "c") and ("a", "bc") differ.
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        for chunk in s.as_bytes().chunks(8) {
            let mut word = [0; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.u64(u64::from_le_bytes(word));
        }
    }
    fn f64s(&mut self, values: &[f64]) {
        for v in values {
            self.u64(v.to_bits());
        }
    }
    fn stamp(&mut self, stamp: Option<quadtwin_ingest::Nanos>) {
        match stamp {
            Some(t) => {
                self.u64(1);
                self.u64(t.0);
            }
            None => self.u64(0),
        }
    }
}

fn digest_item(h: &mut Fnv, item: &ReadItem) {
    match item {
        ReadItem::Pose(p) => {
            h.u64(0);
            h.str(&p.topic);
            h.str(&p.body);
            h.u64(p.log_time.0);
            h.stamp(p.stamp);
            h.str(&p.frame_id);
            h.f64s(&[
                p.pose.position_in_world_m.x,
                p.pose.position_in_world_m.y,
                p.pose.position_in_world_m.z,
            ]);
            let q = p.pose.world_from_body;
            h.f64s(&[q.w, q.i, q.j, q.k]);
        }
        ReadItem::Onboard(o) => {
            h.u64(1);
            h.str(&o.topic);
            h.str(&o.drone);
            h.str(&o.kind.to_string());
            h.u64(o.log_time.0);
            h.stamp(o.stamp);
            h.f64s(&[o.rpy_rad.x, o.rpy_rad.y, o.rpy_rad.z]);
        }
        ReadItem::Reference(r) => {
            h.u64(2);
            h.str(&r.topic);
            h.u64(r.log_time.0);
            h.stamp(r.stamp);
            h.f64s(&[r.position_m.x, r.position_m.y, r.position_m.z]);
        }
    }
}

/// Process CPU time (user + system) from `/proc/self/stat`, in clock ticks of 10 ms.
fn cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line: 12 and 13 after the name.
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(Duration::from_millis((utime + stime) * 10))
}

struct Rep {
    wall: Duration,
    cpu: Option<Duration>,
    items: u64,
    poses: u64,
    items_digest: u64,
    report_digest: u64,
}

fn read_once(path: &str) -> Result<Rep, Box<dyn std::error::Error>> {
    let cpu_before = cpu_time();
    let start = Instant::now();
    // As `quadtwin replay` reads it.
    let file = std::io::BufReader::with_capacity(1 << 16, std::fs::File::open(path)?);
    let mut reader = PoseReader::new(file, ReaderOptions::default());
    let mut h = Fnv::new();
    let (mut items, mut poses) = (0, 0);
    while let Some(item) = reader.next_item()? {
        digest_item(&mut h, &item);
        items += 1;
        poses += u64::from(matches!(item, ReadItem::Pose(_)));
    }
    let report: IngestReport = reader.into_report();
    let wall = start.elapsed();
    let cpu = cpu_before.zip(cpu_time()).map(|(a, b)| b.saturating_sub(a));
    // The report has no serde form; its Debug text holds every field, in a fixed order.
    let mut r = Fnv::new();
    r.str(&format!("{report:?}"));
    Ok(Rep {
        wall,
        cpu,
        items,
        poses,
        items_digest: h.0,
        report_digest: r.0,
    })
}

fn median(mut values: Vec<Duration>) -> Duration {
    values.sort();
    values[values.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::var("QUADTWIN_W1_MCAP").unwrap_or_else(|_| "/tmp/W1.mcap".to_owned());
    if !std::path::Path::new(&path).exists() {
        println!(
            "{path} is missing; make it with\n  quadtwin sim data/scenarios/paper-circle.toml \
             --out {path} --duration-s 600 --truth-every 4"
        );
        return Ok(());
    }
    let reps: usize = std::env::var("QUADTWIN_READ_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5)
        .max(1);
    let mut runs = Vec::new();
    for i in 0..reps {
        let rep = read_once(&path)?;
        println!(
            "rep {i}: wall {:.3} s, cpu {}, {} items ({} poses)",
            rep.wall.as_secs_f64(),
            rep.cpu
                .map_or("n/a".to_owned(), |c| format!("{:.2} s", c.as_secs_f64())),
            rep.items,
            rep.poses
        );
        runs.push(rep);
    }
    let first = &runs[0];
    if runs
        .iter()
        .any(|r| (r.items_digest, r.report_digest) != (first.items_digest, first.report_digest))
    {
        return Err("the digests differ between reads".into());
    }
    let wall = median(runs.iter().map(|r| r.wall).collect());
    let cpu: Vec<Duration> = runs.iter().filter_map(|r| r.cpu).collect();
    println!("median wall {:.3} s", wall.as_secs_f64());
    if !cpu.is_empty() {
        println!("median cpu  {:.2} s", median(cpu).as_secs_f64());
    }
    println!(
        "{:.0} poses/s, real-time factor {:.0}x",
        first.poses as f64 / wall.as_secs_f64(),
        FLIGHT_S / wall.as_secs_f64()
    );
    println!("items digest  {:016x}", first.items_digest);
    println!("report digest {:016x}", first.report_digest);
    Ok(())
}
