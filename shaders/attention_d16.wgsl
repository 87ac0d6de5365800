// Query-tiled attention for head_dim <= 16 (composed in front of attention_tiled.wgsl).
const MAX_D: u32 = 16u;
const D4: u32 = 4u;
const BLOCK_KEYS: u32 = 128u;
