// Query-tiled attention for head_dim <= 64 (composed in front of attention_tiled.wgsl).
const MAX_D: u32 = 64u;
const D4: u32 = 16u;
const BLOCK_KEYS: u32 = 32u;
