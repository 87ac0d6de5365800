//! The entries of a zip archive whose members are stored uncompressed, as torch.save writes
//! them, located in the file's bytes without copying (docs/checkpoints.md, "PyTorch .bin
//! checkpoints"). Read from the central directory at the end of the file (zip64 records
//! included, for archives or members past 4 GiB); each member's data begins after its local
//! header. Compressed, encrypted or multi-disk archives are refused: torch.save writes none.

use std::ops::Range;

use anyhow::{bail, Result};

const EOCD_SIG: u32 = 0x0605_4b50;
const ZIP64_LOCATOR_SIG: u32 = 0x0706_4b50;
const ZIP64_EOCD_SIG: u32 = 0x0606_4b50;
const CENTRAL_SIG: u32 = 0x0201_4b50;
const LOCAL_SIG: u32 = 0x0403_4b50;
/// The fixed part of the end-of-central-directory record.
const EOCD_LEN: usize = 22;
/// The fixed part of a central directory header, and of a local header.
const CENTRAL_LEN: usize = 46;
const LOCAL_LEN: usize = 30;
/// The extra field holding a member's 64-bit sizes and offset.
const ZIP64_EXTRA_ID: u16 = 0x0001;

/// One member: its name and where its bytes are in the file.
#[derive(Debug, Clone)]
pub struct Entry {
    pub name: String,
    pub data: Range<usize>,
}

/// Little-endian reads at absolute positions, each bounds-checked.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn slice(&self, at: usize, len: usize, what: &str) -> Result<&[u8]> {
        match at.checked_add(len).and_then(|end| self.0.get(at..end)) {
            Some(s) => Ok(s),
            None => bail!("{what} at byte {at} runs past the end of the file ({} bytes): truncated", self.0.len()),
        }
    }
    fn u16(&self, at: usize, what: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.slice(at, 2, what)?.try_into().expect("2 bytes")))
    }
    fn u32(&self, at: usize, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.slice(at, 4, what)?.try_into().expect("4 bytes")))
    }
    fn u64(&self, at: usize, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.slice(at, 8, what)?.try_into().expect("8 bytes")))
    }
}

fn to_usize(v: u64, what: &str) -> Result<usize> {
    usize::try_from(v).map_err(|_| anyhow::anyhow!("{what} {v} does not fit this machine's address space"))
}

/// Where the central directory is and how many members it lists.
struct Directory {
    offset: usize,
    size: usize,
    entries: u64,
}

/// The end-of-central-directory record: the last 22 bytes, or earlier by a comment of at
/// most 65535 bytes.
fn find_eocd(b: &Bytes) -> Result<usize> {
    let file = b.0;
    if file.len() < EOCD_LEN {
        bail!("not a zip archive: {} bytes, too short for its end record", file.len());
    }
    let lowest = file.len().saturating_sub(EOCD_LEN + u16::MAX as usize);
    (lowest..=file.len() - EOCD_LEN)
        .rev()
        .find(|&at| file[at..at + 4] == EOCD_SIG.to_le_bytes())
        .ok_or_else(|| anyhow::anyhow!("not a zip archive, or truncated: no end-of-central-directory record"))
}

fn directory(b: &Bytes) -> Result<Directory> {
    let eocd = find_eocd(b)?;
    let what = "the end-of-central-directory record";
    let disk = b.u16(eocd + 4, what)?;
    let cd_disk = b.u16(eocd + 6, what)?;
    let entries = b.u16(eocd + 10, what)?;
    let size = b.u32(eocd + 12, what)?;
    let offset = b.u32(eocd + 16, what)?;
    let zip64 = entries == u16::MAX || size == u32::MAX || offset == u32::MAX;
    if !zip64 {
        if disk != 0 || cd_disk != 0 {
            bail!("a multi-disk zip archive (disk {disk}); torch.save writes one file");
        }
        return Ok(Directory { offset: offset as usize, size: size as usize, entries: entries as u64 });
    }
    let locator = eocd.checked_sub(20).ok_or_else(|| anyhow::anyhow!("zip64 archive without its locator"))?;
    if b.u32(locator, "the zip64 locator")? != ZIP64_LOCATOR_SIG {
        bail!("the end record asks for zip64 but no zip64 locator precedes it: damaged archive");
    }
    let record = to_usize(b.u64(locator + 8, "the zip64 locator")?, "zip64 record offset")?;
    let what = "the zip64 end-of-central-directory record";
    if b.u32(record, what)? != ZIP64_EOCD_SIG {
        bail!("the zip64 locator points at byte {record}, which holds no zip64 end record: damaged archive");
    }
    if b.u32(record + 16, what)? != 0 || b.u32(record + 20, what)? != 0 {
        bail!("a multi-disk zip archive; torch.save writes one file");
    }
    Ok(Directory {
        entries: b.u64(record + 32, what)?,
        size: to_usize(b.u64(record + 40, what)?, "central directory size")?,
        offset: to_usize(b.u64(record + 48, what)?, "central directory offset")?,
    })
}

/// The 64-bit values of a member's zip64 extra field, in the order the zip format gives them,
/// for the 32-bit fields that hold the 0xFFFFFFFF marker.
fn zip64_values(b: &Bytes, extra: Range<usize>, wanted: usize, name: &str) -> Result<Vec<u64>> {
    let mut at = extra.start;
    while at + 4 <= extra.end {
        let id = b.u16(at, "an extra field")?;
        let len = b.u16(at + 2, "an extra field")? as usize;
        if id == ZIP64_EXTRA_ID {
            if len < 8 * wanted {
                bail!("member `{name}`: its zip64 field holds {len} bytes, {} needed", 8 * wanted);
            }
            return (0..wanted).map(|i| b.u64(at + 4 + 8 * i, "a zip64 field")).collect();
        }
        at += 4 + len;
    }
    bail!("member `{name}`: its sizes need a zip64 field, which is missing")
}

/// Every member of the archive `file`, in central directory order.
pub fn entries(file: &[u8]) -> Result<Vec<Entry>> {
    let b = Bytes(file);
    let dir = directory(&b)?;
    if dir.offset.checked_add(dir.size).is_none_or(|end| end > file.len()) {
        bail!(
            "the central directory (bytes {}..+{}) runs past the end of the file ({} bytes): truncated",
            dir.offset,
            dir.size,
            file.len()
        );
    }
    let mut out = Vec::new();
    let mut at = dir.offset;
    for _ in 0..dir.entries {
        let what = "a central directory header";
        if b.u32(at, what)? != CENTRAL_SIG {
            bail!("byte {at} should start a central directory header but does not: damaged archive");
        }
        let flags = b.u16(at + 8, what)?;
        let method = b.u16(at + 10, what)?;
        let mut compressed = b.u32(at + 20, what)? as u64;
        let mut size = b.u32(at + 24, what)? as u64;
        let name_len = b.u16(at + 28, what)? as usize;
        let extra_len = b.u16(at + 30, what)? as usize;
        let comment_len = b.u16(at + 32, what)? as usize;
        let mut local = b.u32(at + 42, what)? as u64;
        let name = String::from_utf8_lossy(b.slice(at + CENTRAL_LEN, name_len, "a member name")?).into_owned();
        let extra = at + CENTRAL_LEN + name_len..at + CENTRAL_LEN + name_len + extra_len;
        let wide = [size, compressed, local].iter().filter(|&&v| v == u32::MAX as u64).count();
        if wide > 0 {
            let mut values = zip64_values(&b, extra, wide, &name)?.into_iter();
            for field in [&mut size, &mut compressed, &mut local] {
                if *field == u32::MAX as u64 {
                    *field = values.next().expect("one value per wide field");
                }
            }
        }
        if flags & 1 != 0 {
            bail!("member `{name}` is encrypted; torch.save writes plain members");
        }
        if method != 0 || compressed != size {
            bail!("member `{name}` is compressed (method {method}); torch.save stores its members uncompressed");
        }
        let local = to_usize(local, "local header offset")?;
        if b.u32(local, "a local header")? != LOCAL_SIG {
            bail!("member `{name}`: byte {local} should start its local header but does not: damaged archive");
        }
        let start = local
            + LOCAL_LEN
            + b.u16(local + 26, "a local header")? as usize
            + b.u16(local + 28, "a local header")? as usize;
        let size = to_usize(size, "member size")?;
        if start.checked_add(size).is_none_or(|end| end > file.len()) {
            bail!(
                "member `{name}` (bytes {start}..+{size}) runs past the end of the file ({} bytes): truncated",
                file.len()
            );
        }
        out.push(Entry { name, data: start..start + size });
        at += CENTRAL_LEN + name_len + extra_len + comment_len;
    }
    Ok(out)
}
