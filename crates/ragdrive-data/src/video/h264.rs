//! H.264 stream headers from an MP4/MOV track: the `avcC` decoder configuration record
//! (ISO/IEC 14496-15 5.3.3), the sequence parameter set fields that decide whether and
//! how a stream can be decoded in-process (ITU-T H.264 7.3.2.1.1 and annex E), and the
//! conversion of length-prefixed samples to the Annex B byte stream a decoder reads.

use anyhow::{bail, Context, Result};

/// What `avcC` holds: the parameter sets and the size of each NAL unit's length prefix.
#[derive(Debug, Clone, PartialEq)]
pub struct AvcConfig {
    pub length_size: usize,
    pub sps: Vec<Vec<u8>>,
    pub pps: Vec<Vec<u8>>,
}

impl AvcConfig {
    pub fn parse(avcc: &[u8]) -> Result<Self> {
        let byte = |i: usize| avcc.get(i).copied().context("`avcC` box is truncated");
        if byte(0)? != 1 {
            bail!("`avcC` has configuration version {}, expected 1", byte(0)?);
        }
        let length_size = (byte(4)? & 3) as usize + 1;
        if length_size == 3 {
            bail!("`avcC` declares 3-byte NAL unit lengths, which ISO/IEC 14496-15 does not allow");
        }
        let mut at = 5;
        let sets = |count: usize, at: &mut usize| -> Result<Vec<Vec<u8>>> {
            (0..count)
                .map(|_| {
                    let len = u16::from_be_bytes([byte(*at)?, byte(*at + 1)?]) as usize;
                    let set = avcc.get(*at + 2..*at + 2 + len).context("`avcC` parameter set is truncated")?;
                    *at += 2 + len;
                    Ok(set.to_vec())
                })
                .collect()
        };
        let sps_count = (byte(at)? & 31) as usize;
        at += 1;
        let sps = sets(sps_count, &mut at)?;
        let pps_count = byte(at)? as usize;
        at += 1;
        let pps = sets(pps_count, &mut at)?;
        if sps.is_empty() || pps.is_empty() {
            bail!("`avcC` holds {} SPS and {} PPS; at least one of each is needed", sps.len(), pps.len());
        }
        Ok(AvcConfig { length_size, sps, pps })
    }

    /// The parameter sets as an Annex B byte stream.
    pub fn annex_b_headers(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for nal in self.sps.iter().chain(&self.pps) {
            out.extend_from_slice(&START_CODE);
            out.extend_from_slice(nal);
        }
        out
    }
}

const START_CODE: [u8; 4] = [0, 0, 0, 1];

/// Appends one sample's NAL units (each prefixed by its `length_size`-byte big-endian
/// length) to `out` as an Annex B byte stream (each after a 4-byte start code).
pub fn sample_to_annex_b(sample: &[u8], length_size: usize, out: &mut Vec<u8>) -> Result<()> {
    let mut at = 0;
    while at < sample.len() {
        let prefix = sample.get(at..at + length_size).context("a NAL unit length prefix is cut off")?;
        let len = prefix.iter().fold(0usize, |acc, &b| (acc << 8) | b as usize);
        let nal = sample
            .get(at + length_size..at + length_size + len)
            .with_context(|| format!("a NAL unit of {len} bytes runs past its sample ({} bytes)", sample.len()))?;
        out.extend_from_slice(&START_CODE);
        out.extend_from_slice(nal);
        at += length_size + len;
    }
    Ok(())
}

/// The sequence parameter set fields ragdrive uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Sps {
    pub profile_idc: u8,
    pub constraint_flags: u8,
    pub chroma_format_idc: u32,
    pub bit_depth_luma: u32,
    pub bit_depth_chroma: u32,
    pub frame_mbs_only: bool,
    /// Size after the frame cropping rectangle.
    pub width: u32,
    pub height: u32,
    /// VUI `video_full_range_flag` (false without VUI signal type).
    pub full_range: bool,
    /// VUI `matrix_coefficients` (2, unspecified, without a colour description).
    pub matrix_coefficients: u8,
    /// VUI `max_num_reorder_frames`, when the bitstream restriction is present.
    pub max_num_reorder_frames: Option<u32>,
}

impl Sps {
    /// Parses an SPS NAL unit (with its one-byte header).
    pub fn parse(nal: &[u8]) -> Result<Self> {
        if nal.first().map(|b| b & 31) != Some(7) {
            bail!("the first `avcC` parameter set is not an SPS");
        }
        let rbsp = unescape(&nal[1..]);
        let mut r = Bits::new(&rbsp);
        let profile_idc = r.bits(8)? as u8;
        let constraint_flags = r.bits(8)? as u8;
        let _level = r.bits(8)?;
        let _id = r.ue()?;
        let (mut chroma_format_idc, mut bit_depth_luma, mut bit_depth_chroma) = (1, 8, 8);
        let mut separate_planes = false;
        if matches!(profile_idc, 100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135) {
            chroma_format_idc = r.ue()?;
            if chroma_format_idc == 3 {
                separate_planes = r.flag()?;
            }
            bit_depth_luma = r.ue()? + 8;
            bit_depth_chroma = r.ue()? + 8;
            let _qpprime_y_zero_transform_bypass = r.flag()?;
            if r.flag()? {
                for i in 0..if chroma_format_idc == 3 { 12 } else { 8 } {
                    if r.flag()? {
                        skip_scaling_list(&mut r, if i < 6 { 16 } else { 64 })?;
                    }
                }
            }
        }
        let _log2_max_frame_num = r.ue()?;
        match r.ue()? {
            0 => {
                r.ue()?;
            }
            1 => {
                r.flag()?;
                r.se()?;
                r.se()?;
                for _ in 0..r.ue()?.min(255) {
                    r.se()?;
                }
            }
            _ => {}
        }
        let _max_num_ref_frames = r.ue()?;
        let _gaps = r.flag()?;
        let width_mbs = r.ue()? as u64 + 1;
        let height_map_units = r.ue()? as u64 + 1;
        let frame_mbs_only = r.flag()?;
        if !frame_mbs_only {
            r.flag()?;
        }
        let _direct_8x8 = r.flag()?;
        let crop = if r.flag()? { [r.ue()?, r.ue()?, r.ue()?, r.ue()?].map(|c| c as u64) } else { [0; 4] };
        // Crop units (H.264 7.4.2.1.1, table 6-1).
        let chroma = if separate_planes { 0 } else { chroma_format_idc };
        let (sub_w, sub_h) = match chroma {
            1 => (2, 2),
            2 => (2, 1),
            _ => (1, 1),
        };
        let (unit_x, unit_y) = if chroma == 0 { (1, 1) } else { (sub_w, sub_h) };
        let unit_y = unit_y * if frame_mbs_only { 1 } else { 2 };
        let coded_w = width_mbs * 16;
        let coded_h = height_map_units * 16 * if frame_mbs_only { 1 } else { 2 };
        let (crop_w, crop_h) = (unit_x * (crop[0] + crop[1]), unit_y * (crop[2] + crop[3]));
        if crop_w >= coded_w || crop_h >= coded_h {
            bail!("SPS crops {crop_w}x{crop_h} pixels from a {coded_w}x{coded_h} picture");
        }
        let mut sps = Sps {
            profile_idc,
            constraint_flags,
            chroma_format_idc,
            bit_depth_luma,
            bit_depth_chroma,
            frame_mbs_only,
            width: u32::try_from(coded_w - crop_w).context("SPS picture width overflows")?,
            height: u32::try_from(coded_h - crop_h).context("SPS picture height overflows")?,
            full_range: false,
            matrix_coefficients: 2,
            max_num_reorder_frames: None,
        };
        if r.flag()? {
            sps.read_vui(&mut r)?;
        }
        Ok(sps)
    }

    fn read_vui(&mut self, r: &mut Bits) -> Result<()> {
        if r.flag()? && r.bits(8)? == 255 {
            r.bits(32)?; // extended sample aspect ratio
        }
        if r.flag()? {
            r.flag()?; // overscan appropriate
        }
        if r.flag()? {
            r.bits(3)?; // video format
            self.full_range = r.flag()?;
            if r.flag()? {
                r.bits(16)?; // colour primaries, transfer characteristics
                self.matrix_coefficients = r.bits(8)? as u8;
            }
        }
        if r.flag()? {
            r.ue()?;
            r.ue()?; // chroma sample locations
        }
        if r.flag()? {
            r.bits(32)?;
            r.bits(32)?;
            r.flag()?; // timing info
        }
        let nal_hrd = r.flag()?;
        if nal_hrd {
            skip_hrd(r)?;
        }
        let vcl_hrd = r.flag()?;
        if vcl_hrd {
            skip_hrd(r)?;
        }
        if nal_hrd || vcl_hrd {
            r.flag()?; // low delay
        }
        r.flag()?; // picture structure present
        if r.flag()? {
            r.flag()?;
            for _ in 0..4 {
                r.ue()?;
            }
            self.max_num_reorder_frames = Some(r.ue()?);
            r.ue()?;
        }
        Ok(())
    }

    /// The profile's name (H.264 annex A), e.g. "High" or "Constrained Baseline".
    pub fn profile_name(&self) -> String {
        let constrained = self.constraint_flags & 0x40 != 0;
        match self.profile_idc {
            66 if constrained => "Constrained Baseline".into(),
            66 => "Baseline".into(),
            77 => "Main".into(),
            88 => "Extended".into(),
            100 => "High".into(),
            110 => "High 10".into(),
            122 => "High 4:2:2".into(),
            244 => "High 4:4:4 Predictive".into(),
            44 => "CAVLC 4:4:4 Intra".into(),
            p => format!("profile_idc {p}"),
        }
    }
}

fn skip_scaling_list(r: &mut Bits, size: usize) -> Result<()> {
    let (mut last, mut next) = (8i64, 8i64);
    for _ in 0..size {
        if next != 0 {
            next = (last + r.se()? + 256).rem_euclid(256);
        }
        if next != 0 {
            last = next;
        }
    }
    Ok(())
}

fn skip_hrd(r: &mut Bits) -> Result<()> {
    let count = r.ue()? as u64 + 1;
    if count > 32 {
        bail!("SPS HRD parameters declare {count} CPB specifications; at most 32 exist");
    }
    r.bits(8)?;
    for _ in 0..count {
        r.ue()?;
        r.ue()?;
        r.flag()?;
    }
    r.bits(20)?;
    Ok(())
}

/// Removes emulation prevention bytes (`00 00 03` -> `00 00`).
fn unescape(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len());
    let mut zeros = 0;
    for &b in data {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        out.push(b);
    }
    out
}

/// Big-endian bit reader with Exp-Golomb codes (H.264 9.1).
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bits<'a> {
    fn new(data: &'a [u8]) -> Self {
        Bits { data, pos: 0 }
    }

    fn bit(&mut self) -> Result<u32> {
        let byte = self.data.get(self.pos / 8).context("SPS is truncated")?;
        let bit = (byte >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Ok(bit as u32)
    }

    fn bits(&mut self, n: u32) -> Result<u32> {
        (0..n).try_fold(0u32, |acc, _| Ok((acc << 1) | self.bit()?))
    }

    fn flag(&mut self) -> Result<bool> {
        Ok(self.bit()? == 1)
    }

    fn ue(&mut self) -> Result<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                bail!("SPS holds an Exp-Golomb code longer than 32 bits");
            }
        }
        Ok(((1u64 << zeros) - 1 + self.bits(zeros)? as u64).min(u32::MAX as u64) as u32)
    }

    fn se(&mut self) -> Result<i64> {
        let k = self.ue()? as i64;
        Ok(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_prefixed_nal_units_become_annex_b() {
        let mut out = Vec::new();
        sample_to_annex_b(&[0, 0, 0, 2, 0x65, 1, 0, 0, 0, 1, 0x41], 4, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 1, 0x65, 1, 0, 0, 0, 1, 0x41]);
        let err = sample_to_annex_b(&[0, 0, 0, 9, 0x65], 4, &mut out).unwrap_err().to_string();
        assert!(err.contains("runs past its sample"), "{err}");
        assert!(sample_to_annex_b(&[0, 0], 4, &mut out).is_err());
    }

    #[test]
    fn emulation_prevention_bytes_are_removed() {
        assert_eq!(unescape(&[0, 0, 3, 1, 0, 0, 3, 0, 3]), [0, 0, 1, 0, 0, 0, 3]);
    }

    #[test]
    fn exp_golomb_codes_decode() {
        // 1 | 010 | 011 | 00100 | 00101 -> ue 0, 1, 2, 3; se of 4 = -2
        let data = [0b1010_0110, 0b0100_0010, 0b1000_0000];
        let mut r = Bits::new(&data);
        assert_eq!([r.ue().unwrap(), r.ue().unwrap(), r.ue().unwrap(), r.ue().unwrap()], [0, 1, 2, 3]);
        assert_eq!(r.se().unwrap(), -2);
    }
}
