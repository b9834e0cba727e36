//! A replay's reader of `run.mcap` (docs/design.md §7.7): the scans a run's CSV records do not
//! hold, and, for a bare MCAP file, the poses too.
//!
//! Opening walks the file once, record by record (it is never read whole into memory), and
//! notes each chunk's place and the ticks it holds; a request for robot k's scan at tick t then
//! decompresses the one chunk that holds it (the last one is kept). The walk reads what
//! [`crate::write::McapRecorder`] writes — channels in the first chunk, every message's sequence
//! number its tick (mod 2³²) — and stops at the first record that is cut short or malformed: a
//! file whose server was killed replays up to its last complete chunk, like any streaming
//! reader recovers it.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{LaserScan, TFMessage};
use mcap::records::{op, Record};

use crate::write::ARENA_METADATA;

/// The magic bytes an MCAP file starts with.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A chunk larger than this is refused (Arena's chunks are about 1 MiB; a hostile or damaged
/// length must not make the viewer allocate gigabytes).
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Robots a bare file may have (larger indexes in a frame name are ignored).
const MAX_ROBOTS: usize = 1024;

/// Where one chunk is and which ticks it holds.
#[derive(Clone, Copy, Debug)]
struct ChunkPlace {
    /// Offset of the chunk record's body in the file.
    body_offset: u64,
    body_len: u64,
    first_tick: u64,
    last_tick: u64,
}

/// Every scan of one chunk, by (robot, tick).
type ChunkScans = HashMap<(usize, u64), LaserScan>;

/// What a channel carries, for the replay.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Topic {
    Scan(usize),
    Tf,
    Other,
}

impl Topic {
    fn of(name: &str) -> Topic {
        if name == "/tf" {
            return Topic::Tf;
        }
        name.strip_prefix("/robot_")
            .and_then(|rest| rest.strip_suffix("/scan"))
            .and_then(|k| k.parse().ok())
            .map_or(Topic::Other, Topic::Scan)
    }
}

/// A robot's ground-truth pose at one tick, as `/tf` gives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BagPose {
    /// Arena x, metres.
    pub x_m: f64,
    /// Arena y, metres.
    pub y_m: f64,
    /// Heading, radians (from the transform's yaw).
    pub heading_rad: f64,
}

/// The ground truth of a `run.mcap`: what a replay of the bare file draws.
pub struct BagTruth {
    /// First tick with a `/tf` message.
    pub first_tick: u64,
    /// `poses[t - first_tick][robot]` from `/tf` (`robot_<k>/base_link`).
    pub poses: Vec<Vec<Option<BagPose>>>,
    /// The `arena` metadata record (arena side, robot radius …), if the file has one.
    pub metadata: HashMap<String, String>,
}

/// An open `run.mcap`: its chunks' places, its channels, the last chunk decoded.
pub struct Bag {
    file: Mutex<File>,
    chunks: Vec<ChunkPlace>,
    channels: HashMap<u16, Topic>,
    /// Whether the walk stopped before the end of the data (a file cut short or damaged).
    pub cut_short: bool,
    /// The scans of the chunk decoded last: (chunk index, (robot, tick) → scan).
    cache: Mutex<Option<(usize, ChunkScans)>>,
}

impl Bag {
    /// Opens `path` and walks it, collecting the ground truth of `/tf`; fails only if it is not
    /// an MCAP file at all or holds no `/tf` message.
    pub fn open(path: &Path) -> Result<(Bag, BagTruth)> {
        let mut file =
            File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let file_len = file.metadata()?.len();
        let mut magic = [0u8; 8];
        file.read_exact(&mut magic)
            .ok()
            .filter(|_| &magic == MAGIC)
            .with_context(|| format!("{} is not an MCAP file", path.display()))?;
        let mut walk = Walk::default();
        walk.run(&mut file, file_len);
        let Some(first_tick) = walk.tf.iter().map(|(t, _)| *t).min() else {
            bail!("{} has no /tf message to replay", path.display());
        };
        let last_tick = walk.tf.iter().map(|(t, _)| *t).max().unwrap_or(first_tick);
        // A replay keeps one slot per tick: a file whose ticks are far sparser than Arena
        // writes them (one /tf per tick) is not one of its runs.
        if last_tick - first_tick >= 2 * walk.tf.len() as u64 + 1024 {
            bail!(
                "{}: {} /tf messages spread over ticks {first_tick}..={last_tick}: not a run Arena recorded",
                path.display(),
                walk.tf.len()
            );
        }
        let robot_count = walk
            .tf
            .iter()
            .flat_map(|(_, poses)| poses.iter().map(|(k, _)| k + 1))
            .max()
            .unwrap_or(0);
        let mut poses = vec![vec![None; robot_count]; (last_tick - first_tick + 1) as usize];
        for (tick, robots) in walk.tf {
            for (k, pose) in robots {
                poses[(tick - first_tick) as usize][k] = Some(pose);
            }
        }
        let bag = Bag {
            file: Mutex::new(file),
            chunks: walk.chunks,
            channels: walk.channels,
            cut_short: walk.cut_short,
            cache: Mutex::new(None),
        };
        let truth = BagTruth {
            first_tick,
            poses,
            metadata: walk.metadata,
        };
        Ok((bag, truth))
    }

    /// Robot `robot`'s scan at `tick`, if the file has it.
    pub fn scan(&self, robot: usize, tick: u64) -> Option<LaserScan> {
        // Chunks are in file order, which is tick order.
        let index = self.chunks.partition_point(|c| c.last_tick < tick);
        if !(self.chunks.get(index)?.first_tick..=self.chunks[index].last_tick).contains(&tick) {
            return None;
        }
        let mut cache = self.cache.lock().expect("the bag's cache lock");
        if cache.as_ref().map(|(i, _)| *i) != Some(index) {
            *cache = Some((index, self.scans_of(self.chunks[index]).ok()?));
        }
        cache.as_ref()?.1.get(&(robot, tick)).cloned()
    }

    /// Every scan of one chunk.
    fn scans_of(&self, place: ChunkPlace) -> Result<ChunkScans> {
        let mut body = vec![0u8; place.body_len as usize];
        {
            let mut file = self.file.lock().expect("the bag's file lock");
            file.seek(SeekFrom::Start(place.body_offset))?;
            file.read_exact(&mut body)?;
        }
        let Record::Chunk { header, data } = mcap::read::parse_record(op::CHUNK, &body)? else {
            bail!("not a chunk at offset {}", place.body_offset);
        };
        let mut scans = HashMap::new();
        for record in mcap::read::ChunkReader::new(header, &data)? {
            if let Record::Message { header, data } = record? {
                if let Some(Topic::Scan(robot)) = self.channels.get(&header.channel_id) {
                    if let Ok(scan) = LaserScan::decode(&data) {
                        scans.insert((*robot, u64::from(header.sequence)), scan);
                    }
                }
            }
        }
        Ok(scans)
    }
}

/// One pass over a file's records.
#[derive(Default)]
struct Walk {
    chunks: Vec<ChunkPlace>,
    channels: HashMap<u16, Topic>,
    metadata: HashMap<String, String>,
    /// (tick, [(robot, pose)]) of every `/tf` message, in file order.
    tf: Vec<(u64, Vec<(usize, BagPose)>)>,
    cut_short: bool,
}

impl Walk {
    /// Reads every top-level record after the magic until the end of the data section, or
    /// until a record is cut short or malformed (then `cut_short`).
    fn run(&mut self, file: &mut File, file_len: u64) {
        let mut offset = MAGIC.len() as u64;
        loop {
            match self.record(file, file_len, offset) {
                Ok(Some(next)) => offset = next,
                Ok(None) => break,
                Err(_) => {
                    self.cut_short = true;
                    break;
                }
            }
        }
    }

    /// Reads the record at `offset`; the offset of the next one, or `None` at the end of the
    /// data section.
    fn record(&mut self, file: &mut File, file_len: u64, offset: u64) -> Result<Option<u64>> {
        let mut head = [0u8; 9];
        file.seek(SeekFrom::Start(offset))?;
        file.read_exact(&mut head)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let body_offset = offset + 9;
        if len > file_len.saturating_sub(body_offset) {
            bail!("a record at offset {offset} is cut short");
        }
        let next = body_offset + len;
        match opcode {
            // The data section ends here: the summary repeats what the walk has seen.
            op::DATA_END | op::FOOTER => return Ok(None),
            op::CHUNK | op::METADATA | op::CHANNEL => {}
            _ => return Ok(Some(next)),
        }
        if len > MAX_CHUNK_BYTES {
            bail!("a record of {len} bytes at offset {offset}");
        }
        let mut body = vec![0u8; len as usize];
        file.read_exact(&mut body)?;
        match mcap::read::parse_record(opcode, &body)? {
            Record::Chunk { header, data } => {
                let mut ticks = (u64::MAX, 0u64);
                for record in mcap::read::ChunkReader::new(header, &data)? {
                    match record? {
                        Record::Channel(channel) => {
                            self.channels.insert(channel.id, Topic::of(&channel.topic));
                        }
                        Record::Message { header, data } => {
                            let tick = u64::from(header.sequence);
                            ticks = (ticks.0.min(tick), ticks.1.max(tick));
                            if self.channels.get(&header.channel_id) == Some(&Topic::Tf) {
                                self.on_tf(tick, &data);
                            }
                        }
                        _ => {}
                    }
                }
                if ticks.0 <= ticks.1 {
                    self.chunks.push(ChunkPlace {
                        body_offset,
                        body_len: len,
                        first_tick: ticks.0,
                        last_tick: ticks.1,
                    });
                }
            }
            Record::Channel(channel) => {
                self.channels.insert(channel.id, Topic::of(&channel.topic));
            }
            Record::Metadata(metadata) if metadata.name == ARENA_METADATA => {
                self.metadata.extend(metadata.metadata);
            }
            _ => {}
        }
        Ok(Some(next))
    }

    /// Notes the poses of one `/tf` message (undecodable ones are skipped).
    fn on_tf(&mut self, tick: u64, data: &[u8]) {
        let Ok(tf) = TFMessage::decode(data) else {
            return;
        };
        let poses = tf
            .transforms
            .iter()
            .filter_map(|t| {
                let robot = t
                    .child_frame_id
                    .strip_prefix("robot_")?
                    .strip_suffix("/base_link")?
                    .parse()
                    .ok()
                    .filter(|k| *k < MAX_ROBOTS)?;
                let pose = BagPose {
                    x_m: t.transform.translation.x,
                    y_m: t.transform.translation.y,
                    heading_rad: t.transform.rotation.yaw_rad(),
                };
                Some((robot, pose))
            })
            .collect();
        self.tf.push((tick, poses));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::write::{tests::record, FILE_NAME};

    #[test]
    fn reads_back_every_scan_and_pose_the_recorder_wrote() {
        let dir = tempfile::tempdir().unwrap();
        let expected = record(dir.path(), 6);
        let (bag, truth) = Bag::open(&dir.path().join(FILE_NAME)).unwrap();
        assert!(!bag.cut_short);
        assert!(bag.chunks.len() >= 2, "the recorder's flush ended a chunk");
        assert_eq!(truth.first_tick, 0);
        assert_eq!(truth.poses.len(), 6);
        assert_eq!(truth.metadata["arena_side_m"], "2.5");
        for (tick, (observations, robots)) in expected.iter().enumerate() {
            for (k, obs) in observations.iter().enumerate() {
                assert_eq!(
                    bag.scan(k, tick as u64).as_ref(),
                    Some(&obs.scan),
                    "{k} {tick}"
                );
                let pose = truth.poses[tick][k].unwrap();
                assert_eq!(
                    (pose.x_m, pose.y_m),
                    (robots[k].pose.x_m, robots[k].pose.y_m)
                );
                assert!((pose.heading_rad - robots[k].pose.heading_rad).abs() < 1e-12);
            }
        }
        assert_eq!(bag.scan(0, 6), None, "no such tick");
        assert_eq!(bag.scan(2, 3), None, "no such robot");
    }

    #[test]
    fn a_file_cut_anywhere_replays_up_to_its_last_whole_chunk_or_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), 6);
        let whole = std::fs::read(dir.path().join(FILE_NAME)).unwrap();
        let cut_path = dir.path().join("cut.mcap");
        let mut replayed = Vec::new();
        // Every length, from nothing to the whole file less its last byte, in steps that
        // cross every record boundary region.
        for len in (0..whole.len()).step_by(97) {
            std::fs::write(&cut_path, &whole[..len]).unwrap();
            match Bag::open(&cut_path) {
                Ok((bag, truth)) => {
                    let ticks = truth.poses.len() as u64;
                    // every tick it replays has its scans
                    for tick in 0..ticks {
                        assert!(bag.scan(0, tick).is_some(), "len {len} tick {tick}");
                    }
                    replayed.push(ticks);
                }
                Err(e) => {
                    let e = format!("{e:#}");
                    assert!(
                        e.contains("not an MCAP file") || e.contains("no /tf"),
                        "{e}"
                    );
                }
            }
        }
        // Cut after the flush at tick 2, the first 3 ticks replay; more once the file is whole.
        assert!(replayed.contains(&3), "{replayed:?}");
        assert!(replayed.windows(2).all(|w| w[0] <= w[1]), "{replayed:?}");
        // Garbage after the magic is refused, not a panic.
        let mut garbage = MAGIC.to_vec();
        garbage.extend((0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
        std::fs::write(&cut_path, &garbage).unwrap();
        assert!(Bag::open(&cut_path).is_err());
    }
}
