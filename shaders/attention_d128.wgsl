// Query-tiled attention for head_dim <= 128 (composed in front of attention_tiled.wgsl).
const MAX_D: u32 = 128u;
const D4: u32 = 32u;
const BLOCK_KEYS: u32 = 16u;
