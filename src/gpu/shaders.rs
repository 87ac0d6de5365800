//! The WGSL files and how a shader module's text is composed from them: the variant's
//! `enable` directives, a block of compile-time defines, then the variant's prelude files,
//! then the kernel's own files, in that order (docs/kernels.md).
//!
//! Weight formats and storages are preludes: a kernel that reads weights through `w1` /
//! `w4` (embedding, top-k) is compiled once per entry of [`WEIGHT_VARIANTS`], the matmuls
//! once per entry of [`MATMUL_WEIGHT_VARIANTS`], with the word source and the loader
//! composed in front, so the kernel body exists once and the storage is a specialisation.

use super::kernel::Variant;
use super::texture::WEIGHT_TEXTURE_WIDTH;

/// One WGSL file of `shaders/`, embedded at build time.
#[derive(Debug, Clone, Copy)]
pub struct WgslFile {
    pub name: &'static str,
    pub text: &'static str,
}

/// `wgsl!("norm.wgsl")`: the file `shaders/norm.wgsl`, embedded.
macro_rules! wgsl {
    ($file:literal) => {
        $crate::gpu::shaders::WgslFile {
            name: $file,
            text: include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/", $file)),
        }
    };
}
pub(crate) use wgsl;

/// A compile-time constant rendered in front of a module's files as `const NAME: u32 = Vu;`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Define {
    pub name: &'static str,
    pub value: u32,
}

impl Define {
    pub const fn u32(name: &'static str, value: u32) -> Self {
        Self { name, value }
    }

    /// The WGSL line that declares the constant.
    pub fn render(&self) -> String {
        format!("const {}: u32 = {}u;\n", self.name, self.value)
    }
}

/// What [`Composition::locate`] names the block of rendered directives and defines.
pub const DEFINES_FILE: &str = "<defines>";

/// The parts of one shader module, in composition order.
pub struct Composition<'a> {
    /// WGSL extensions, rendered as `enable NAME;` (directives must precede declarations).
    pub enables: &'a [&'static str],
    pub defines: &'a [Define],
    pub files: Vec<WgslFile>,
}

impl Composition<'_> {
    /// The composed WGSL text.
    pub fn text(&self) -> String {
        // One line per directive and define, and every file ends with a newline, so plain
        // concatenation keeps line numbers simple.
        let mut text: String = self.enables.iter().map(|e| format!("enable {e};\n")).collect();
        text.extend(self.defines.iter().map(Define::render));
        text.extend(self.files.iter().map(|f| f.text));
        text
    }

    /// Lines in front of the first file: one per directive and per define.
    fn header_lines(&self) -> usize {
        self.enables.len() + self.defines.len()
    }

    /// Maps a line of the composed text (from 1) back to (file, line) for error messages.
    pub fn locate(&self, composed_line: usize) -> (&'static str, usize) {
        let mut line = composed_line;
        if line <= self.header_lines() {
            return (DEFINES_FILE, line);
        }
        line -= self.header_lines();
        for file in &self.files {
            let n = file.text.lines().count();
            if line <= n {
                return (file.name, line);
            }
            line -= n;
        }
        (self.files.last().map_or(DEFINES_FILE, |f| f.name), line)
    }
}

/// Storage format of a weight-like operand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WeightFormat {
    F32,
    /// f16 pairs packed into u32 words; rows padded to an even length.
    F16,
    /// ggml's q8_0: blocks of 32 values of a row, one f16 scale and 32 i8 quants each
    /// (layout in docs/kernels.md, quantiser in `kernels::quant`).
    Q8_0,
    /// ggml's q4_0: blocks of 32 values of a row, one f16 scale and 32 4-bit quants each.
    Q4_0,
}

impl WeightFormat {
    /// Every format, in the order of each storage's entries in [`WEIGHT_VARIANTS`] (the
    /// kernel tests run each in each storage).
    pub const ALL: &'static [WeightFormat] = &[Self::F32, Self::F16, Self::Q8_0, Self::Q4_0];

    /// The format's name on the command line, and that of its buffer loader in
    /// [`WEIGHT_VARIANTS`] ([`WeightFormat::loader_name`]).
    pub const fn variant_name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F16 => "f16",
            Self::Q8_0 => "q8_0",
            Self::Q4_0 => "q4_0",
        }
    }

    /// Whether this is a block-quantised format.
    pub const fn is_quantised(self) -> bool {
        matches!(self, Self::Q8_0 | Self::Q4_0)
    }

    /// u32 words one row of `cols` values occupies: the row stride the loaders take.
    /// Quantised rows hold ceil(cols / 32) blocks: their quants, then their f16 scales in
    /// pairs (docs/kernels.md).
    pub const fn row_words(self, cols: usize) -> usize {
        let blocks = cols.div_ceil(32);
        match self {
            Self::F32 => cols,
            Self::F16 => cols.div_ceil(2),
            Self::Q8_0 => 8 * blocks + blocks.div_ceil(2),
            Self::Q4_0 => 4 * blocks + blocks.div_ceil(2),
        }
    }

    /// Storage bits per weight of a row whose length is a multiple of 32.
    pub const fn bits_per_weight(self) -> f64 {
        match self {
            Self::F32 => 32.0,
            Self::F16 => 16.0,
            Self::Q8_0 => 8.5,
            Self::Q4_0 => 4.5,
        }
    }

    /// The format the video tower and projector take when the decoder takes `self`:
    /// q4_0 would be a coarse approximation of features every token attends to, so the
    /// tower stops at q8_0 (docs/checkpoints.md).
    pub const fn for_tower(self) -> Self {
        match self {
            Self::Q4_0 => Self::Q8_0,
            other => other,
        }
    }
}

/// Where a weight matrix's words live on the device: the word source a loader reads them
/// through (words_buffer.wgsl or words_texture.wgsl).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WeightStorage {
    /// A storage buffer per chunk, rows `WeightFormat::row_words` apart.
    Buffer,
    /// An rgba32uint texture per chunk, rows padded to a multiple of 4 words
    /// (src/gpu/texture.rs): on lavapipe texel fetches read weights faster than storage
    /// loads (docs/lavapipe.md).
    Texture,
}

impl WeightStorage {
    pub const ALL: &'static [WeightStorage] = &[Self::Buffer, Self::Texture];

    /// The name in `RAGDRIVE_WEIGHT_STORAGE`, benchmark output and descriptions.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Buffer => "buffer",
            Self::Texture => "texture",
        }
    }

    /// Row stride in words of `cols` values of `format` in this storage.
    pub const fn row_stride(self, format: WeightFormat, cols: usize) -> usize {
        let words = format.row_words(cols);
        match self {
            Self::Buffer => words,
            Self::Texture => words.next_multiple_of(4),
        }
    }
}

impl WeightFormat {
    /// The name of the loader variant (in [`WEIGHT_VARIANTS`]) that reads this format from
    /// `storage`: the format's own name for buffers, with `_texture` for textures.
    pub const fn loader_name(self, storage: WeightStorage) -> &'static str {
        match (storage, self) {
            (WeightStorage::Buffer, _) => self.variant_name(),
            (WeightStorage::Texture, Self::F32) => "f32_texture",
            (WeightStorage::Texture, Self::F16) => "f16_texture",
            (WeightStorage::Texture, Self::Q8_0) => "q8_0_texture",
            (WeightStorage::Texture, Self::Q4_0) => "q4_0_texture",
        }
    }
}

/// A format's loaders (`w1` / `w4` / `w8` / `w_block_dot`, the format's files) behind each
/// word source (`w_word` / `w_words2` / `w_words4` over the binding `w` at slot 1): the
/// variants [buffer, texture] composed in front of a kernel that reads weights.
macro_rules! loaders {
    ($format:expr, $($file:literal),+) => {
        [
            Variant::prelude(
                $format.loader_name(WeightStorage::Buffer),
                &[wgsl!("words_buffer.wgsl"), $(wgsl!($file)),+],
            ),
            Variant {
                name: $format.loader_name(WeightStorage::Texture),
                enables: &[],
                defines: TEXTURE_DEFINES,
                prelude: &[wgsl!("words_texture.wgsl"), $(wgsl!($file)),+],
            },
        ]
    };
}

/// What words_texture.wgsl takes from the host.
const TEXTURE_DEFINES: &[Define] = &[Define::u32("W_TEXTURE_WIDTH", WEIGHT_TEXTURE_WIDTH)];

/// The name of the variant of [`WORD_SOURCE_VARIANTS`] that reads words from `storage`.
pub const fn word_source_name(storage: WeightStorage) -> &'static str {
    match storage {
        WeightStorage::Buffer => "words_buffer",
        WeightStorage::Texture => "words_texture",
    }
}

/// The word sources alone, one variant per storage, for a kernel that reads raw weight
/// words (the weight-read peak, `kernels::read_peak`).
pub const WORD_SOURCE_VARIANTS: &[Variant] = &[
    Variant::prelude(word_source_name(WeightStorage::Buffer), &[wgsl!("words_buffer.wgsl")]),
    Variant {
        name: word_source_name(WeightStorage::Texture),
        enables: &[],
        defines: TEXTURE_DEFINES,
        prelude: &[wgsl!("words_texture.wgsl")],
    },
];

const F32_LOADERS: [Variant; 2] = loaders!(WeightFormat::F32, "weights_f32.wgsl", "weights_block_by_w8.wgsl");
const F16_LOADERS: [Variant; 2] = loaders!(WeightFormat::F16, "weights_f16.wgsl", "weights_block_by_w8.wgsl");
const Q8_0_LOADERS: [Variant; 2] = loaders!(WeightFormat::Q8_0, "weights_q8_0.wgsl");
const Q4_0_LOADERS: [Variant; 2] = loaders!(WeightFormat::Q4_0, "weights_q4_0.wgsl");

/// The variant name of the f16 loader that reads the same words from a storage buffer as
/// `vec2<f16>` (shader-f16; [`crate::gpu::KernelPolicy::weight_variant`] picks it).
pub const F16_NATIVE_VARIANT: &str = "f16_native";
const F16_NATIVE_LOADER: Variant = Variant::prelude_enabling(
    F16_NATIVE_VARIANT,
    &["f16"],
    &[wgsl!("weights_f16_native.wgsl"), wgsl!("weights_block_by_w8.wgsl")],
);

/// Every format's loaders, the buffer ones first.
const LOADERS: [Variant; 8] = [
    F32_LOADERS[0],
    F16_LOADERS[0],
    Q8_0_LOADERS[0],
    Q4_0_LOADERS[0],
    F32_LOADERS[1],
    F16_LOADERS[1],
    Q8_0_LOADERS[1],
    Q4_0_LOADERS[1],
];

/// [`LOADERS`] followed by the native f16 loader.
const fn with_native_f16(loaders: [Variant; 8]) -> [Variant; 9] {
    let mut out = [F16_NATIVE_LOADER; 9];
    let mut i = 0;
    while i < loaders.len() {
        out[i] = loaders[i];
        i += 1;
    }
    out
}

/// One variant per weight format and storage, for the kernels that read weights outside
/// the matmuls (embedding, top-k): the word source and the format's loader composed in
/// front of the kernel.
pub const WEIGHT_VARIANTS: &[Variant] = &LOADERS;

/// The matmul and matrix-vector kernels' variants: [`WEIGHT_VARIANTS`] and the native f16
/// loader, which the kernel policy runs for f16 weights in buffers where the device has
/// SHADER_F16.
pub const MATMUL_WEIGHT_VARIANTS: &[Variant] = &with_native_f16(LOADERS);

#[cfg(test)]
mod tests {
    use super::*;

    /// The matmuls' loaders are the other kernels' and the native f16 one, which are every
    /// (format, storage) pair's: a loader added to one list only is caught here.
    #[test]
    fn matmul_variants_are_the_weight_variants_and_native_f16() {
        let names = |variants: &[Variant]| variants.iter().map(|v| v.name).collect::<Vec<_>>();
        let mut want = names(WEIGHT_VARIANTS);
        want.push(F16_NATIVE_VARIANT);
        assert_eq!(names(MATMUL_WEIGHT_VARIANTS), want);
    }

    /// The q8_0 / q4_0 loaders derive a row's block count from its stride
    /// (floor(2 stride / 17), floor(2 stride / 9)); a texture row's padding must not change it.
    #[test]
    fn block_counts_survive_texture_row_padding() {
        for cols in 1..=4200 {
            for &storage in WeightStorage::ALL {
                let stride = |format| storage.row_stride(format, cols);
                assert_eq!(2 * stride(WeightFormat::Q8_0) / 17, cols.div_ceil(32), "q8_0 {cols} {storage:?}");
                assert_eq!(2 * stride(WeightFormat::Q4_0) / 9, cols.div_ceil(32), "q4_0 {cols} {storage:?}");
            }
        }
    }

    #[test]
    fn only_the_native_f16_loader_needs_a_device_feature() {
        for variant in MATMUL_WEIGHT_VARIANTS {
            let want =
                if variant.name == F16_NATIVE_VARIANT { wgpu::Features::SHADER_F16 } else { wgpu::Features::empty() };
            assert_eq!(variant.features(), want, "{}", variant.name);
        }
    }
}
