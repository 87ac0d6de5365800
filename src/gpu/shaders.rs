//! The WGSL sources and how kernels are composed from them.
//!
//! Kernels that read weights (matmul, embedding, top-k) are compiled twice: once with the
//! f32 loader and once with the packed-f16 loader placed in front of the kernel body, so the
//! kernel code exists once and the storage format is a specialisation.

/// Storage format of a weight-like operand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WeightFormat {
    F32,
    /// f16 pairs packed into u32 words; rows padded to an even length.
    F16,
}

/// A shader module source: its file names and the composed text.
pub struct ShaderSource {
    pub name: &'static str,
    pub files: &'static [(&'static str, &'static str)],
}

macro_rules! wgsl {
    ($file:literal) => {
        ($file, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/", $file)))
    };
}

pub const MATMUL_F32: ShaderSource =
    ShaderSource { name: "matmul_f32", files: &[wgsl!("weights_f32.wgsl"), wgsl!("matmul.wgsl")] };
pub const MATMUL_F16: ShaderSource =
    ShaderSource { name: "matmul_f16", files: &[wgsl!("weights_f16.wgsl"), wgsl!("matmul.wgsl")] };
pub const EMBEDDING_F32: ShaderSource =
    ShaderSource { name: "embedding_f32", files: &[wgsl!("weights_f32.wgsl"), wgsl!("embedding.wgsl")] };
pub const EMBEDDING_F16: ShaderSource =
    ShaderSource { name: "embedding_f16", files: &[wgsl!("weights_f16.wgsl"), wgsl!("embedding.wgsl")] };
pub const TOPK_F32: ShaderSource =
    ShaderSource { name: "topk_f32", files: &[wgsl!("weights_f32.wgsl"), wgsl!("topk.wgsl")] };
pub const TOPK_F16: ShaderSource =
    ShaderSource { name: "topk_f16", files: &[wgsl!("weights_f16.wgsl"), wgsl!("topk.wgsl")] };
pub const ELEMENTWISE: ShaderSource = ShaderSource { name: "elementwise", files: &[wgsl!("elementwise.wgsl")] };
pub const NORM: ShaderSource = ShaderSource { name: "norm", files: &[wgsl!("reduce.wgsl"), wgsl!("norm.wgsl")] };
pub const ROPE: ShaderSource = ShaderSource { name: "rope", files: &[wgsl!("rope.wgsl")] };
pub const IM2COL: ShaderSource = ShaderSource { name: "im2col", files: &[wgsl!("im2col.wgsl")] };
pub const ATTENTION: ShaderSource = ShaderSource {
    name: "attention",
    files: &[wgsl!("reduce.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention.wgsl")],
};
/// Query-tiled attention, one module per head-dim bucket (head_dim padded with zeros to it).
pub const ATTENTION_TILED_D16: ShaderSource = ShaderSource {
    name: "attention_tiled_d16",
    files: &[wgsl!("attention_d16.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
};
pub const ATTENTION_TILED_D32: ShaderSource = ShaderSource {
    name: "attention_tiled_d32",
    files: &[wgsl!("attention_d32.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
};
pub const ATTENTION_TILED_D64: ShaderSource = ShaderSource {
    name: "attention_tiled_d64",
    files: &[wgsl!("attention_d64.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
};
pub const ATTENTION_TILED_D128: ShaderSource = ShaderSource {
    name: "attention_tiled_d128",
    files: &[wgsl!("attention_d128.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
};
pub const ATTENTION_TILED_D256: ShaderSource = ShaderSource {
    name: "attention_tiled_d256",
    files: &[wgsl!("attention_d256.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
};
pub const ARGMAX: ShaderSource = ShaderSource { name: "argmax", files: &[wgsl!("argmax.wgsl")] };
pub const L2NORM: ShaderSource = ShaderSource { name: "l2norm", files: &[wgsl!("reduce.wgsl"), wgsl!("l2norm.wgsl")] };
pub const GEMM: ShaderSource = ShaderSource { name: "gemm", files: &[wgsl!("gemm.wgsl")] };
pub const ELEMENTWISE_GRAD: ShaderSource =
    ShaderSource { name: "elementwise_grad", files: &[wgsl!("elementwise.wgsl"), wgsl!("elementwise_grad.wgsl")] };
pub const COLUMN_SUMS: ShaderSource = ShaderSource { name: "column_sums", files: &[wgsl!("column_sums.wgsl")] };
pub const TRIPLET: ShaderSource = ShaderSource { name: "triplet", files: &[wgsl!("triplet.wgsl")] };
pub const ADAM: ShaderSource = ShaderSource { name: "adam", files: &[wgsl!("adam.wgsl")] };
pub const VIDEO_ROWS: ShaderSource = ShaderSource { name: "video_rows", files: &[wgsl!("video_rows.wgsl")] };

/// Every module the engine compiles (the naga tests validate and translate each one).
pub const ALL: &[&ShaderSource] = &[
    &MATMUL_F32,
    &MATMUL_F16,
    &EMBEDDING_F32,
    &EMBEDDING_F16,
    &TOPK_F32,
    &TOPK_F16,
    &ELEMENTWISE,
    &NORM,
    &ROPE,
    &IM2COL,
    &ATTENTION,
    &ATTENTION_TILED_D16,
    &ATTENTION_TILED_D32,
    &ATTENTION_TILED_D64,
    &ATTENTION_TILED_D128,
    &ATTENTION_TILED_D256,
    &ARGMAX,
    &L2NORM,
    &GEMM,
    &ELEMENTWISE_GRAD,
    &COLUMN_SUMS,
    &TRIPLET,
    &ADAM,
    &VIDEO_ROWS,
];

impl ShaderSource {
    /// The composed WGSL text.
    pub fn text(&self) -> String {
        // Every file ends with a newline, so plain concatenation keeps line numbers simple.
        self.files.iter().map(|(_, t)| *t).collect()
    }

    /// Maps a line of the composed text back to (file, line) for error messages.
    pub fn locate(&self, composed_line: usize) -> (&'static str, usize) {
        let mut line = composed_line;
        for (file, text) in self.files {
            let n = text.lines().count();
            if line <= n {
                return (file, line);
            }
            line -= n;
        }
        (self.files.last().map(|f| f.0).unwrap_or("?"), line)
    }
}

pub fn matmul(format: WeightFormat) -> &'static ShaderSource {
    match format {
        WeightFormat::F32 => &MATMUL_F32,
        WeightFormat::F16 => &MATMUL_F16,
    }
}

pub fn embedding(format: WeightFormat) -> &'static ShaderSource {
    match format {
        WeightFormat::F32 => &EMBEDDING_F32,
        WeightFormat::F16 => &EMBEDDING_F16,
    }
}

pub fn topk(format: WeightFormat) -> &'static ShaderSource {
    match format {
        WeightFormat::F32 => &TOPK_F32,
        WeightFormat::F16 => &TOPK_F16,
    }
}

/// The query-tiled attention module for a head dimension (1..=256): the smallest bucket of
/// 16, 32, 64, 128, 256 that holds it.
pub fn attention_tiled(head_dim: usize) -> Option<&'static ShaderSource> {
    Some(match head_dim {
        1..=16 => &ATTENTION_TILED_D16,
        17..=32 => &ATTENTION_TILED_D32,
        33..=64 => &ATTENTION_TILED_D64,
        65..=128 => &ATTENTION_TILED_D128,
        129..=256 => &ATTENTION_TILED_D256,
        _ => return None,
    })
}
