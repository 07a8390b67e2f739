//! Recordings as ROS 2 and Foxglove users have them: a rosbag2 bag directory (its
//! `metadata.yaml` and the files it lists), several MCAP files given as one flight, and
//! compressed files and messages.
//!
//! - [`metadata`]: `metadata.yaml` (rosbag2 versions 1–9).
//! - [`flight`]: [`FlightReader`], the poses of every file of a flight merged into one stream
//!   in time order, with one [`crate::IngestReport`].
//!
//! [`FlightSource::resolve`] turns what the user gave (`replay BAG_DIR`, `replay a.mcap b.mcap`)
//! into the files to read, in order, each with its file-mode compression, and the bag's
//! message-mode compression. File-mode compression (`rosbag2_0.mcap.zstd`, or `.lz4`) is
//! decompressed as a stream, so nothing is unpacked to disk and memory stays bounded;
//! message-mode compression (each message's data compressed, the MCAP itself not) is undone
//! per message by the pose reader ([`crate::ReaderOptions::message_compression`]).

pub mod flight;
pub mod metadata;

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use crate::error::{IngestError, Result};
use crate::mcap_summary::{SummaryRead, read_summary};

pub use flight::{FlightReader, FlightStream};
pub use metadata::{BagFile, BagMetadata, BagTopic};

/// Read buffer of a file, bytes.
const FILE_BUFFER: usize = 1 << 16;

/// A compression applied to a whole file or to each message's data.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Compression {
    /// Not compressed.
    #[default]
    None,
    /// Zstandard (rosbag2's `zstd`).
    Zstd,
    /// LZ4 frames.
    Lz4,
}

impl Compression {
    /// From rosbag2's `compression_format` (`""`, `zstd`, `lz4`).
    pub fn from_format(format: &str) -> Option<Self> {
        match format {
            "" | "none" => Some(Self::None),
            "zstd" => Some(Self::Zstd),
            "lz4" => Some(Self::Lz4),
            _ => None,
        }
    }

    /// From a file name's last extension: `.zstd`/`.zst` and `.lz4`; anything else is none.
    pub fn from_file_name(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some("zstd" | "zst") => Self::Zstd,
            Some("lz4") => Self::Lz4,
            _ => Self::None,
        }
    }

    /// `reader`'s bytes decompressed as they are read (`path` names it in errors).
    pub fn stream(
        self,
        reader: impl Read + Send + 'static,
        path: &Path,
    ) -> Result<Box<dyn Read + Send>> {
        let failed = |e: std::io::Error| IngestError::Flight {
            path: path.to_owned(),
            detail: format!("cannot start {self} decompression: {e}"),
        };
        Ok(match self {
            Self::None => Box::new(reader),
            Self::Zstd => Box::new(zstd::stream::read::Decoder::new(reader).map_err(failed)?),
            Self::Lz4 => Box::new(lz4::Decoder::new(reader).map_err(failed)?),
        })
    }

    /// Decompresses one message's data, at most `limit` bytes of it; `Err` says why not.
    pub fn decompress(self, data: &[u8], limit: usize) -> std::result::Result<Vec<u8>, String> {
        let mut out = Vec::new();
        let read = match self {
            Self::None => return Ok(data.to_vec()),
            Self::Zstd => zstd::stream::read::Decoder::new(data)
                .and_then(|d| d.take(limit as u64 + 1).read_to_end(&mut out)),
            Self::Lz4 => {
                lz4::Decoder::new(data).and_then(|d| d.take(limit as u64 + 1).read_to_end(&mut out))
            }
        };
        match read {
            Ok(n) if n > limit => Err(format!("{self} data decompresses past {limit} bytes")),
            Ok(_) => Ok(out),
            Err(e) => Err(format!("{self} data of {} bytes: {e}", data.len())),
        }
    }
}

impl std::fmt::Display for Compression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::None => "uncompressed",
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
        })
    }
}

/// One file of a flight.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FlightFile {
    /// Where it is.
    pub path: PathBuf,
    /// Its file-mode compression.
    pub compression: Compression,
}

impl FlightFile {
    /// Opens the file as a stream of MCAP bytes, decompressing it on the fly.
    pub fn open(&self) -> Result<Box<dyn Read + Send>> {
        let file = File::open(&self.path).map_err(|source| IngestError::Open {
            path: self.path.clone(),
            source,
        })?;
        let buffered = BufReader::with_capacity(FILE_BUFFER, file);
        self.compression.stream(buffered, &self.path)
    }

    /// Its MCAP summary section (footer, chunk index, statistics, schemas and channels), read
    /// from the end of the file; `None` for a compressed file, which can only be read from the
    /// start (its summary is not looked for).
    pub fn summary(&self) -> Result<Option<SummaryRead>> {
        if self.compression != Compression::None {
            return Ok(None);
        }
        let open_error = |source| IngestError::Open {
            path: self.path.clone(),
            source,
        };
        let mut file = File::open(&self.path).map_err(open_error)?;
        Ok(Some(read_summary(&mut file).map_err(open_error)?))
    }

    /// Its size on disk, bytes (0 when unknown).
    pub fn bytes_on_disk(&self) -> u64 {
        std::fs::metadata(&self.path).map_or(0, |m| m.len())
    }
}

/// What one flight is read from: its files in order, and the bag's description if it is one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FlightSource {
    /// The files, in recording order.
    pub files: Vec<FlightFile>,
    /// Compression of each message's data (rosbag2 `compression_mode: message`).
    pub message_compression: Compression,
    /// The bag's `metadata.yaml`, when the flight is a bag directory.
    pub bag: Option<BagMetadata>,
}

impl FlightSource {
    /// What `paths` name: one rosbag2 bag directory, or one or more MCAP files (each maybe
    /// file-compressed, told by its extension).
    pub fn resolve(paths: &[PathBuf]) -> Result<Self> {
        match paths {
            [] => Err(IngestError::Flight {
                path: PathBuf::new(),
                detail: "no recording given".to_owned(),
            }),
            [dir] if dir.is_dir() => Self::bag(dir),
            _ => {
                if let Some(dir) = paths.iter().find(|p| p.is_dir()) {
                    return Err(IngestError::Flight {
                        path: dir.clone(),
                        detail: "a bag directory is given alone, not among other files".to_owned(),
                    });
                }
                let files = paths
                    .iter()
                    .map(|path| FlightFile {
                        compression: Compression::from_file_name(path),
                        path: path.clone(),
                    })
                    .collect();
                Ok(Self {
                    files,
                    message_compression: Compression::None,
                    bag: None,
                })
            }
        }
    }

    /// A rosbag2 bag directory, by its `metadata.yaml`.
    fn bag(dir: &Path) -> Result<Self> {
        let yaml = dir.join("metadata.yaml");
        if !yaml.is_file() {
            return Err(IngestError::Flight {
                path: dir.to_owned(),
                detail: "a directory without metadata.yaml is not a rosbag2 bag (`ros2 bag \
                         reindex DIR` writes one; or give its .mcap files in time order)"
                    .to_owned(),
            });
        }
        let meta = BagMetadata::read(&yaml)?;
        let bad = |detail: String| IngestError::Flight {
            path: yaml.clone(),
            detail,
        };
        match meta.storage.as_str() {
            "mcap" => {}
            "sqlite3" => {
                return Err(bad(format!(
                    "storage sqlite3 is not read; convert the bag to MCAP with `ros2 bag convert \
                     -i {} -o out.yaml`, out.yaml holding `output_bags: [{{uri: {}_mcap, \
                     storage_id: mcap}}]`, then replay {}_mcap",
                    dir.display(),
                    dir.display(),
                    dir.display()
                )));
            }
            other => return Err(bad(format!("storage {other:?} is not read (only mcap)"))),
        }
        let format = Compression::from_format(&meta.compression_format).ok_or_else(|| {
            bad(format!(
                "compression_format {:?} is not one of zstd, lz4",
                meta.compression_format
            ))
        })?;
        let (file_compression, message_compression) = match meta.compression_mode.as_str() {
            "" | "none" => (Compression::None, Compression::None),
            "file" => (format, Compression::None),
            "message" => (Compression::None, format),
            other => {
                return Err(bad(format!(
                    "compression_mode {other:?} is not one of file, message"
                )));
            }
        };
        let mut files = Vec::with_capacity(meta.relative_file_paths.len());
        for relative in &meta.relative_file_paths {
            let path = dir.join(relative);
            if !path.is_file() {
                return Err(bad(format!(
                    "lists {relative}, which is not in {}",
                    dir.display()
                )));
            }
            let compression = match file_compression {
                Compression::None => Compression::from_file_name(&path),
                named => named,
            };
            files.push(FlightFile { path, compression });
        }
        Ok(Self {
            files,
            message_compression,
            bag: Some(meta),
        })
    }

    /// The flight's name for outputs: the bag directory, or the file (the first one and how
    /// many follow).
    pub fn label(&self) -> String {
        if let Some(bag) = &self.bag {
            let dir = bag.path.parent().unwrap_or(&bag.path);
            return dir.display().to_string();
        }
        match self.files.as_slice() {
            [one] => one.path.display().to_string(),
            [first, rest @ ..] => format!("{} (+{} files)", first.path.display(), rest.len()),
            [] => String::new(),
        }
    }

    /// Bytes on disk, all files.
    pub fn bytes_on_disk(&self) -> u64 {
        self.files.iter().map(FlightFile::bytes_on_disk).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_data_round_trips_through_both_codecs_and_garbage_is_an_error() {
        let data: Vec<u8> = (0..5000u32).map(|i| (i % 7) as u8).collect();
        let zstd_data = zstd::bulk::compress(&data, 3).unwrap_or_default();
        assert_eq!(
            Compression::Zstd.decompress(&zstd_data, 1 << 20),
            Ok(data.clone())
        );
        let too_big = Compression::Zstd.decompress(&zstd_data, 100);
        assert_eq!(
            too_big,
            Err("zstd data decompresses past 100 bytes".to_owned())
        );
        let err = Compression::Zstd
            .decompress(b"not zstd", 1 << 20)
            .err()
            .unwrap_or_default();
        assert!(err.starts_with("zstd data of 8 bytes: "), "{err}");
        assert_eq!(Compression::None.decompress(b"abc", 1), Ok(b"abc".to_vec()));
    }

    #[test]
    fn file_compressed_recordings_are_read_as_streams() -> Result<()> {
        use crate::recording::{RecordingOptions, RecordingWriter};
        use crate::time::Nanos;
        use nalgebra::{Point3, UnitQuaternion};
        use std::io::Write;

        let mut writer = RecordingWriter::new(
            std::io::Cursor::new(Vec::new()),
            RecordingOptions::default(),
        )?;
        writer.add_drone("uav1")?;
        for i in 0..50u64 {
            let t = Nanos(1_000_000_000 + i * 4_000_000);
            let p = Point3::new(i as f64, 0.0, 1.0);
            writer.write_pose("uav1", t, t, "world", p, UnitQuaternion::identity())?;
        }
        let mcap = writer.finish()?.into_inner();
        let dir = tempfile::tempdir()?;
        let zstd_path = dir.path().join("flight.mcap.zstd");
        std::fs::write(&zstd_path, zstd::bulk::compress(&mcap, 3)?)?;
        let lz4_path = dir.path().join("flight.mcap.lz4");
        let mut encoder = lz4::EncoderBuilder::new().build(std::fs::File::create(&lz4_path)?)?;
        encoder.write_all(&mcap)?;
        let (_, finished) = encoder.finish();
        finished?;
        for path in [zstd_path, lz4_path] {
            let source = FlightSource::resolve(std::slice::from_ref(&path))?;
            let mut reader = FlightReader::open(&source, &crate::ReaderOptions::default())?;
            let mut poses = 0;
            while reader.next_item()?.is_some() {
                poses += 1;
            }
            assert_eq!(poses, 50, "{}", path.display());
        }
        Ok(())
    }

    #[test]
    fn a_bag_directory_names_what_is_wrong_with_it() -> Result<()> {
        let dir = tempfile::tempdir()?;
        let resolve = || {
            FlightSource::resolve(&[dir.path().to_owned()])
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        assert!(resolve().ends_with("a directory without metadata.yaml is not a rosbag2 bag (`ros2 bag reindex DIR` writes one; or give its .mcap files in time order)"), "{}", resolve());
        let yaml = |mode: &str| {
            format!(
                "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  \
                 relative_file_paths: [b_0.mcap.zstd]\n  compression_format: zstd\n  \
                 compression_mode: {mode}\n"
            )
        };
        std::fs::write(dir.path().join("metadata.yaml"), yaml("file"))?;
        assert!(
            resolve().contains("metadata.yaml: lists b_0.mcap.zstd, which is not in "),
            "{}",
            resolve()
        );
        std::fs::write(dir.path().join("b_0.mcap.zstd"), b"")?;
        let source = FlightSource::resolve(&[dir.path().to_owned()])?;
        assert_eq!(source.files[0].compression, Compression::Zstd);
        assert_eq!(source.message_compression, Compression::None);
        std::fs::write(dir.path().join("metadata.yaml"), yaml("storage"))?;
        assert!(
            resolve().ends_with("compression_mode \"storage\" is not one of file, message"),
            "{}",
            resolve()
        );
        Ok(())
    }

    #[test]
    fn compression_is_told_by_the_last_extension() {
        for (name, c) in [
            ("b/rosbag2_0.mcap.zstd", Compression::Zstd),
            ("f.mcap.zst", Compression::Zstd),
            ("f.mcap.lz4", Compression::Lz4),
            ("f.mcap", Compression::None),
        ] {
            assert_eq!(Compression::from_file_name(Path::new(name)), c, "{name}");
        }
    }
}
