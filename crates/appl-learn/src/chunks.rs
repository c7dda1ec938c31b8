//! Append-only chunk files of fixed-size records: how a checkpoint keeps APPLE's dataset and
//! APPLR's replay buffer. A chunk holds the records pushed during one checkpoint interval, in
//! order, so replaying every chunk of a card rebuilds the ring buffer exactly. A file is a
//! 16-byte header — the record kind's 8-byte tag and two sizes (u32, little-endian) the record
//! length depends on — then the records. The card names each chunk with its length, hash and
//! record count; a chunk left by a run killed after its last checkpoint is not named and is
//! overwritten by the resumed run.

use crate::checkpoint::{CheckpointError, FileRef, Fnv1a, check_ref};
use std::io::{Read, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

/// A record kind a chunk can hold.
pub trait ChunkRecord: Sized {
    /// The file's tag.
    const MAGIC: [u8; 8];
    /// The two sizes the record length depends on (saved in the header).
    fn dims(&self) -> [u32; 2];
    fn record_len(dims: [u32; 2]) -> usize;
    fn encode(&self, out: &mut Vec<u8>);
    /// `record` is [`ChunkRecord::record_len`] bytes.
    fn decode(record: &[u8], dims: [u32; 2]) -> Result<Self, String>;
}

/// Little-endian fields read in order (a record's decoder).
pub struct Fields<'a> {
    bytes: &'a [u8],
}

impl<'a> Fields<'a> {
    pub fn new(bytes: &'a [u8]) -> Fields<'a> {
        Fields { bytes }
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.bytes.split_at(N);
        self.bytes = rest;
        head.try_into().expect("N bytes")
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }

    pub fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
}

const HEADER_LEN: usize = 16;

/// The name of chunk `index` (from 1) of the stream `stream` (e.g. `dataset`), relative to the card.
pub fn chunk_name(stream: &str, index: usize) -> String {
    format!("{stream}/chunk-{index:06}.bin")
}

/// Appends records to one chunk file (created afresh).
pub struct ChunkWriter<T> {
    path: PathBuf,
    name: String,
    out: std::io::BufWriter<std::fs::File>,
    hash: Fnv1a,
    bytes: u64,
    records: u64,
    dims: Option<[u32; 2]>,
    buffer: Vec<u8>,
    kind: PhantomData<T>,
}

impl<T: ChunkRecord> ChunkWriter<T> {
    /// Chunk `index` of `stream` beside `card_file`.
    pub fn create(card_file: &Path, stream: &str, index: usize) -> Result<ChunkWriter<T>, CheckpointError> {
        let name = chunk_name(stream, index);
        let path = card_file.parent().unwrap_or(Path::new(".")).join(&name);
        let io = |source| CheckpointError::Io { file: path.clone(), source };
        std::fs::create_dir_all(path.parent().expect("a stream directory")).map_err(io)?;
        let file = std::fs::File::create(&path).map_err(io)?;
        Ok(ChunkWriter {
            path: path.clone(),
            name,
            out: std::io::BufWriter::with_capacity(1 << 20, file),
            hash: Fnv1a::default(),
            bytes: 0,
            records: 0,
            dims: None,
            buffer: Vec::new(),
            kind: PhantomData,
        })
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), CheckpointError> {
        self.out.write_all(bytes).map_err(|source| CheckpointError::Io { file: self.path.clone(), source })?;
        self.hash.update(bytes);
        self.bytes += bytes.len() as u64;
        Ok(())
    }

    pub fn append(&mut self, records: &[T]) -> Result<(), CheckpointError> {
        for r in records {
            let dims = r.dims();
            match self.dims {
                None => {
                    let mut header = T::MAGIC.to_vec();
                    header.extend_from_slice(&dims[0].to_le_bytes());
                    header.extend_from_slice(&dims[1].to_le_bytes());
                    self.write(&header)?;
                    self.dims = Some(dims);
                }
                Some(d) if d != dims => {
                    return Err(CheckpointError::Mismatch {
                        file: self.path.clone(),
                        message: format!("a record of sizes {dims:?} in a chunk of {d:?}"),
                    });
                }
                Some(_) => {}
            }
            let mut buffer = std::mem::take(&mut self.buffer);
            buffer.clear();
            r.encode(&mut buffer);
            debug_assert_eq!(buffer.len(), T::record_len(dims));
            self.write(&buffer)?;
            self.buffer = buffer;
            self.records += 1;
        }
        Ok(())
    }

    pub fn records(&self) -> u64 {
        self.records
    }

    /// Flushes and syncs the chunk; what a card then names.
    pub fn seal(self) -> Result<FileRef, CheckpointError> {
        let io = |source| CheckpointError::Io { file: self.path.clone(), source };
        let file = self.out.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(FileRef { file: self.name, bytes: self.bytes, fnv1a: self.hash.hex(), samples: self.records })
    }
}

/// The records of a card's chunks, in order, read as they are consumed. A chunk's length and
/// hash are checked when its last record has been read.
pub struct Chunks<T> {
    dir: PathBuf,
    chunks: std::collections::VecDeque<FileRef>,
    open: Option<OpenChunk>,
    kind: PhantomData<T>,
}

struct OpenChunk {
    path: PathBuf,
    expected: FileRef,
    reader: std::io::BufReader<std::fs::File>,
    hash: Fnv1a,
    bytes: u64,
    records: u64,
    dims: [u32; 2],
    record: Vec<u8>,
}

impl<T: ChunkRecord> Chunks<T> {
    /// The records of `chunks` (paths relative to `dir`).
    pub fn open(dir: &Path, chunks: &[FileRef]) -> Chunks<T> {
        Chunks { dir: dir.to_path_buf(), chunks: chunks.to_vec().into(), open: None, kind: PhantomData }
    }

    fn next_record(&mut self) -> Result<Option<T>, CheckpointError> {
        loop {
            if self.open.is_none() {
                let Some(expected) = self.chunks.pop_front() else { return Ok(None) };
                let path = self.dir.join(&expected.file);
                let io = |source| CheckpointError::Io { file: path.clone(), source };
                let mut reader = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(&path).map_err(io)?);
                let mut hash = Fnv1a::default();
                let (mut bytes, mut dims) = (0, [0, 0]);
                if expected.samples > 0 {
                    let mut header = [0u8; HEADER_LEN];
                    reader.read_exact(&mut header).map_err(io)?;
                    if header[..8] != T::MAGIC {
                        return Err(CheckpointError::Mismatch {
                            file: path.clone(),
                            message: format!(
                                "not a chunk of `{}` records",
                                String::from_utf8_lossy(&T::MAGIC).trim_end_matches('\0')
                            ),
                        });
                    }
                    let u32_at = |i: usize| u32::from_le_bytes(header[i..i + 4].try_into().expect("4 bytes"));
                    dims = [u32_at(8), u32_at(12)];
                    if T::record_len(dims) > 1 << 24 {
                        return Err(CheckpointError::Mismatch {
                            file: path.clone(),
                            message: format!("implausible record sizes {dims:?} in its header"),
                        });
                    }
                    hash.update(&header);
                    bytes = HEADER_LEN as u64;
                }
                self.open = Some(OpenChunk {
                    record: vec![0; T::record_len(dims)],
                    path,
                    expected,
                    reader,
                    hash,
                    bytes,
                    records: 0,
                    dims,
                });
            }
            let c = self.open.as_mut().expect("opened above");
            if c.records < c.expected.samples {
                let io = |source| CheckpointError::Io { file: c.path.clone(), source };
                c.reader.read_exact(&mut c.record).map_err(io)?;
                c.hash.update(&c.record);
                c.bytes += c.record.len() as u64;
                c.records += 1;
                let r = T::decode(&c.record, c.dims)
                    .map_err(|message| CheckpointError::Mismatch { file: c.path.clone(), message })?;
                return Ok(Some(r));
            }
            // Every record is read: the chunk must end here, with the length and hash saved.
            let mut rest = Vec::new();
            c.reader.read_to_end(&mut rest).map_err(|source| CheckpointError::Io { file: c.path.clone(), source })?;
            c.hash.update(&rest);
            check_ref(&c.path, &c.expected, c.bytes + rest.len() as u64, &c.hash.hex())?;
            self.open = None;
        }
    }
}

impl<T: ChunkRecord> Iterator for Chunks<T> {
    type Item = Result<T, String>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().map_err(|e| e.to_string()).transpose()
    }
}
