//! Byte-level completeness of PNG, JPEG and WebP files, checked before any pixel is decoded.
//! A JPEG decoder fills what a truncated file lacks with grey and reports success, so a
//! cut-off frame would otherwise pass as a whole one; these checks walk the file's
//! structure instead (PNG: the chunk list up to `IEND`; JPEG: the marker segments and
//! scan data up to the end-of-image marker, ITU T.81 annex B; WebP: the RIFF size and
//! the chunk list it spans, RFC 9649), which costs no decoding.

/// Why a PNG file is incomplete, if it is.
pub(crate) fn png_problem(bytes: &[u8]) -> Option<String> {
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        return Some("it does not start with the PNG signature".to_string());
    }
    let mut at = 8;
    loop {
        let Some(header) = bytes.get(at..at + 8) else {
            return Some(format!("it ends at byte {} without an IEND chunk", bytes.len()));
        };
        let len = u32::from_be_bytes(header[..4].try_into().expect("4 bytes")) as usize;
        let kind = String::from_utf8_lossy(&header[4..8]).into_owned();
        // Chunk: length, type, data, CRC.
        let end = at + 12 + len;
        if end > bytes.len() {
            return Some(format!("it ends inside its {kind:?} chunk at byte {at}, which needs {} bytes", 12 + len));
        }
        if kind == "IEND" {
            return None;
        }
        at = end;
    }
}

/// Why a JPEG file is incomplete, if it is: no end-of-image marker, a segment that runs
/// past the end, or less scan data than one bit per 8x8 block of a component (every
/// block's DC coefficient takes at least one bit, so a shorter scan cannot code the
/// declared size).
pub(crate) fn jpeg_problem(bytes: &[u8]) -> Option<String> {
    if !bytes.starts_with(&[0xff, 0xd8]) {
        return Some("it does not start with the JPEG start-of-image marker".to_string());
    }
    let mut at = 2;
    let mut scan_bytes = 0usize;
    let mut min_blocks: Option<u64> = None;
    loop {
        // A marker: 0xFF (fill bytes repeat it), then its code.
        if bytes.get(at) != Some(&0xff) {
            return Some(match bytes.get(at) {
                None => format!("it ends at byte {} without its end-of-image marker", bytes.len()),
                Some(b) => format!("byte {at} is {b:#04x} where a marker must start"),
            });
        }
        while bytes.get(at) == Some(&0xff) {
            at += 1;
        }
        let Some(&code) = bytes.get(at) else {
            return Some(format!("it ends at byte {} without its end-of-image marker", bytes.len()));
        };
        at += 1;
        match code {
            0xd9 => {
                return match min_blocks {
                    Some(blocks) if (scan_bytes as u64) * 8 < blocks => Some(format!(
                        "its scan data ({scan_bytes} bytes) is too short for the {blocks} blocks its frame header declares"
                    )),
                    Some(_) => None,
                    None => Some("it has no frame header".to_string()),
                };
            }
            0x01 | 0xd0..=0xd7 => continue,
            _ => {}
        }
        let Some(len) = bytes.get(at..at + 2).map(|b| u16::from_be_bytes([b[0], b[1]]) as usize) else {
            return Some(format!("it ends inside the marker at byte {}", at - 2));
        };
        let end = at + len;
        if len < 2 || end > bytes.len() {
            return Some(format!("the segment of marker {code:#04x} at byte {} runs past the end of the file", at - 2));
        }
        if is_frame_header(code) {
            min_blocks = frame_min_blocks(&bytes[at + 2..end]);
        }
        at = end;
        if code == 0xda {
            // Entropy-coded data runs to the next marker other than a stuffed 0xFF00
            // or a restart marker.
            let start = at;
            while at < bytes.len() {
                if bytes[at] == 0xff && bytes.get(at + 1).is_some_and(|&b| b != 0 && !(0xd0..=0xd7).contains(&b)) {
                    break;
                }
                at += 1;
            }
            scan_bytes += at - start;
        }
    }
}

/// Why a WebP file is incomplete, if it is: a RIFF size beyond the file's end, or a
/// chunk running past the RIFF data, or no image chunk (`VP8 `, `VP8L`, or `VP8X`).
pub(crate) fn webp_problem(bytes: &[u8]) -> Option<String> {
    if bytes.len() < 12 || &bytes[..4] != b"RIFF" || &bytes[8..12] != b"WEBP" {
        return Some("it does not start with a RIFF WEBP header".to_string());
    }
    let riff_size = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes")) as usize;
    let end = 8 + riff_size;
    if end > bytes.len() {
        return Some(format!("its RIFF header declares {end} bytes but the file has {}", bytes.len()));
    }
    let (mut at, mut image) = (12, false);
    while at < end {
        let Some(header) = bytes.get(at..at + 8).filter(|_| at + 8 <= end) else {
            return Some(format!("it ends inside a chunk header at byte {at}"));
        };
        let kind = &header[..4];
        let len = u32::from_le_bytes(header[4..].try_into().expect("4 bytes")) as usize;
        // Chunk data is padded to an even length.
        let next = at + 8 + len + len % 2;
        if next > end {
            return Some(format!("its {:?} chunk at byte {at} runs past the RIFF data", String::from_utf8_lossy(kind)));
        }
        image |= matches!(kind, b"VP8 " | b"VP8L" | b"VP8X");
        at = next;
    }
    (!image).then(|| "it holds no image chunk".to_string())
}

/// SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC).
fn is_frame_header(code: u8) -> bool {
    (0xc0..=0xcf).contains(&code) && !matches!(code, 0xc4 | 0xc8 | 0xcc)
}

/// The fewest 8x8 blocks any component of the frame has; `None` if the header is short.
/// Frame header: precision, height u16, width u16, components, then per component its
/// id, sampling factors (H << 4 | V) and quantisation table.
fn frame_min_blocks(header: &[u8]) -> Option<u64> {
    let height = u16::from_be_bytes([*header.get(1)?, *header.get(2)?]) as u64;
    let width = u16::from_be_bytes([*header.get(3)?, *header.get(4)?]) as u64;
    let components = header.get(6..6 + 3 * *header.get(5)? as usize)?;
    let sampling: Vec<(u64, u64)> =
        components.chunks_exact(3).map(|c| ((c[1] >> 4) as u64, (c[1] & 15) as u64)).collect();
    let h_max = sampling.iter().map(|s| s.0).max()?.max(1);
    let v_max = sampling.iter().map(|s| s.1).max()?.max(1);
    sampling
        .iter()
        .map(|&(h, v)| (width * h).div_ceil(h_max).div_ceil(8) * (height * v).div_ceil(v_max).div_ceil(8))
        .min()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoded(format: image::ImageFormat) -> Vec<u8> {
        let image = image::RgbImage::from_fn(40, 24, |x, y| image::Rgb([x as u8 * 6, y as u8 * 9, 77]));
        let mut out = std::io::Cursor::new(Vec::new());
        image.write_to(&mut out, format).unwrap();
        out.into_inner()
    }

    #[test]
    fn whole_files_pass_and_every_cut_is_found() {
        let png = encoded(image::ImageFormat::Png);
        let jpeg = encoded(image::ImageFormat::Jpeg);
        let webp = encoded(image::ImageFormat::WebP);
        assert_eq!(webp_problem(&webp), None);
        for keep in 0..webp.len() {
            assert!(webp_problem(&webp[..keep]).is_some(), "WebP cut to {keep} bytes passes");
        }
        assert_eq!(png_problem(&png), None);
        assert_eq!(jpeg_problem(&jpeg), None);
        for keep in 8..png.len() {
            assert!(png_problem(&png[..keep]).is_some(), "PNG cut to {keep} bytes passes");
        }
        for keep in 2..jpeg.len() {
            assert!(jpeg_problem(&jpeg[..keep]).is_some(), "JPEG cut to {keep} bytes passes");
        }
        // Trailing bytes after the end are not the decoder's business.
        let mut padded = jpeg.clone();
        padded.extend_from_slice(&[0; 7]);
        assert_eq!(jpeg_problem(&padded), None);
    }

    #[test]
    fn a_jpeg_declaring_more_blocks_than_its_scan_codes_is_refused() {
        let mut jpeg = encoded(image::ImageFormat::Jpeg);
        let sof = (0..jpeg.len() - 1).find(|&i| jpeg[i] == 0xff && jpeg[i + 1] == 0xc0).unwrap();
        jpeg[sof + 5..sof + 9].copy_from_slice(&[0x10, 0x00, 0x10, 0x00]); // 4096 x 4096
        let problem = jpeg_problem(&jpeg).unwrap();
        assert!(problem.contains("is too short for the") && problem.contains("blocks"), "{problem}");
    }
}
