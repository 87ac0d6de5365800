//! The WGSL files and how a shader module's text is composed from them: the variant's
//! `enable` directives, a block of compile-time defines, then the variant's prelude files,
//! then the kernel's own files, in that order (docs/kernels.md).
//!
//! Weight formats are preludes: a kernel that reads weights through `w1` / `w4` (embedding,
//! top-k) is compiled once per entry of [`WEIGHT_VARIANTS`], the matmuls once per entry of
//! [`MATMUL_WEIGHT_VARIANTS`], with the loader composed in front, so the kernel body exists
//! once and the storage format is a specialisation.

use super::kernel::Variant;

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
    /// Every format, in the order of [`WEIGHT_VARIANTS`] (the kernel tests run each).
    pub const ALL: &'static [WeightFormat] = &[Self::F32, Self::F16, Self::Q8_0, Self::Q4_0];

    /// The name of this format's entry in [`WEIGHT_VARIANTS`] (and on the command line).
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

/// Each format's loader (`w1` / `w4` / `w_block` over the binding `w` at slot 1), composed
/// in front of a kernel that reads weights.
const F32_LOADER: Variant =
    Variant::prelude(WeightFormat::F32.variant_name(), &[wgsl!("weights_f32.wgsl"), wgsl!("weights_block_by_w4.wgsl")]);
const F16_LOADER: Variant =
    Variant::prelude(WeightFormat::F16.variant_name(), &[wgsl!("weights_f16.wgsl"), wgsl!("weights_block_by_w4.wgsl")]);
const Q8_0_LOADER: Variant = Variant::prelude(WeightFormat::Q8_0.variant_name(), &[wgsl!("weights_q8_0.wgsl")]);
const Q4_0_LOADER: Variant = Variant::prelude(WeightFormat::Q4_0.variant_name(), &[wgsl!("weights_q4_0.wgsl")]);

/// The variant name of the f16 loader that reads the same words as `vec2<f16>` (shader-f16;
/// [`crate::gpu::KernelPolicy::weight_variant`] picks it).
pub const F16_NATIVE_VARIANT: &str = "f16_native";
const F16_NATIVE_LOADER: Variant = Variant::prelude_enabling(
    F16_NATIVE_VARIANT,
    &["f16"],
    &[wgsl!("weights_f16_native.wgsl"), wgsl!("weights_block_by_w4.wgsl")],
);

/// One variant per weight format, for the kernels that read weights outside the matmuls
/// (embedding, top-k): the format's loader composed in front of the kernel.
pub const WEIGHT_VARIANTS: &[Variant] = &[F32_LOADER, F16_LOADER, Q8_0_LOADER, Q4_0_LOADER];

/// The matmul and matrix-vector kernels' variants: one per weight format and the native
/// f16 loader, which the kernel policy runs for f16 weights where the device has SHADER_F16.
pub const MATMUL_WEIGHT_VARIANTS: &[Variant] = &[F32_LOADER, F16_LOADER, F16_NATIVE_LOADER, Q8_0_LOADER, Q4_0_LOADER];

#[cfg(test)]
mod tests {
    use super::*;

    /// The matmuls' loaders are every format's, in order, and the native f16 one: a format
    /// added to one list only is caught here.
    #[test]
    fn matmul_variants_are_the_formats_and_native_f16() {
        let names = |variants: &[Variant]| variants.iter().map(|v| v.name).collect::<Vec<_>>();
        let mut want = names(WEIGHT_VARIANTS);
        want.insert(2, F16_NATIVE_VARIANT);
        assert_eq!(names(MATMUL_WEIGHT_VARIANTS), want);
        let formats: Vec<_> = WeightFormat::ALL.iter().map(|f| f.variant_name()).collect();
        assert_eq!(names(WEIGHT_VARIANTS), formats);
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
